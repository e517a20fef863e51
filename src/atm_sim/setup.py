from glob import glob

from setuptools import find_packages, setup

package_name = "atm_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*launch.[pxy][yma]*")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ATM decision-support maintainers",
    maintainer_email="maintainers@atm-decision-support.org",
    description="Traffic, wind and weather simulator of the ATM decision-support stack.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "simulator = atm_sim.simulator:main",
            "player = atm_sim.player:main",
            "surveillance_replay = atm_sim.surveillance_replay:main",
        ],
    },
)
