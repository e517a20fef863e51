"""Problems of the thesis as configurations: conflict (3.4), weather (4.2), Example 3.2, quadrotor
(4.3)."""
