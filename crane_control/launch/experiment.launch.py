"""Bring up the paper's experiment: simulator, controller and CSV logger.

    ros2 launch crane_control experiment.launch.py law:=lqr case:=heavy_payload

The same three executables, parameter files and parameters that ``scripts/experiment``
starts as processes (that script is what runs where ``ros2 launch`` is not installed); the
cases are those of :data:`crane_control.scenarios.CASES`.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from crane_control.laws import LAWS
from crane_control.scenarios import CASES, GAINS_FILE, TESTBED_FILE

CASE_FILES = {name: case.params_file or TESTBED_FILE for name, case in CASES.items()}
"""The simulator's file laid over testbed.yaml per case (testbed.yaml again: no change)."""


def generate_launch_description() -> LaunchDescription:
    params = PathJoinSubstitution([FindPackageShare("crane_control"), "params"])
    law = LaunchConfiguration("law")
    case = LaunchConfiguration("case")
    case_file = PythonExpression([repr(CASE_FILES), "['", case, "']"])
    testbed = PathJoinSubstitution([params, TESTBED_FILE])
    gains = PathJoinSubstitution([params, GAINS_FILE])
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "law", default_value="apdsmc", description="control law", choices=list(LAWS)
            ),
            DeclareLaunchArgument(
                "case",
                default_value="nominal",
                description="|".join(CASE_FILES),
                choices=list(CASE_FILES),
            ),
            DeclareLaunchArgument(
                "output_dir", default_value="runs/launch", description="logger run folder"
            ),
            Node(
                package="crane_control",
                executable="logger",
                name="crane_logger",
                parameters=[{"output_dir": LaunchConfiguration("output_dir")}],
            ),
            Node(
                package="crane_control",
                executable="controller",
                name="crane_controller",
                parameters=[testbed, gains, {"law": law}],
            ),
            Node(
                package="crane_sim",
                executable="sim",
                name="crane_sim",
                parameters=[testbed, PathJoinSubstitution([params, case_file])],
            ),
        ]
    )
