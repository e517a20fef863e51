from setuptools import find_packages, setup

package_name = "atm_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "scenarios/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        (
            "share/" + package_name + "/scenarios",
            ["atm_common/scenarios/default.yaml", "atm_common/scenarios/thesis_conflicts.yaml"],
        ),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ATM decision-support maintainers",
    maintainer_email="maintainers@atm-decision-support.org",
    description="Domain model, scenario and airspace files, message conversions and ROS helpers "
    "shared by the simulator and the decision nodes of the ATM decision-support stack.",
    license="Apache-2.0",
)
