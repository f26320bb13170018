"""Start the rope_sim simulator node with its parameter file.

    ros2 launch rope_sim rope_sim.launch.py
    ros2 launch rope_sim rope_sim.launch.py level:=my_level.tmx params_file:=/path/to/params.yaml
    ros2 launch rope_sim rope_sim.launch.py teleop:=true teleop_prefix:='xterm -e'

Keyboard teleoperation reads keys from a terminal, which a launched process does not have, so by
default it is not started here: run ``ros2 run rope_sim teleop_keyboard`` in another terminal
(the launch prints this). With ``teleop:=true`` it is started too, inside the terminal program
named by ``teleop_prefix`` (default ``xterm -e``; e.g. ``gnome-terminal --``).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    params_file = LaunchConfiguration('params_file')
    level = LaunchConfiguration('level')
    teleop = LaunchConfiguration('teleop')
    teleop_prefix = LaunchConfiguration('teleop_prefix')

    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('rope_sim'), 'config', 'rope_sim.yaml']),
            description='ROS parameter file for the simulator nodes'),
        DeclareLaunchArgument(
            'level',
            default_value='default.tmx',
            description="Tiled map: a path, or a file name in the package's levels/ folder "
                        '(overrides the parameter file)'),
        DeclareLaunchArgument(
            'teleop', default_value='false',
            description='Also start teleop_keyboard in its own terminal (see teleop_prefix)'),
        DeclareLaunchArgument(
            'teleop_prefix', default_value='xterm -e',
            description='Terminal program that hosts teleop_keyboard when teleop:=true'),

        # No `name=`: the sim process may hold several nodes, and a name remap would rename all.
        Node(
            package='rope_sim',
            executable='sim',
            output='screen',
            emulate_tty=True,
            parameters=[params_file, {'level': level}],
        ),

        LogInfo(
            condition=UnlessCondition(teleop),
            msg='rope_sim: to drive the avatar, run in another terminal: '
                'ros2 run rope_sim teleop_keyboard'),
        Node(
            condition=IfCondition(teleop),
            package='rope_sim',
            executable='teleop_keyboard',
            prefix=teleop_prefix,
            output='screen',
        ),
    ])
