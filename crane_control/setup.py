from glob import glob

from setuptools import find_packages, setup

package_name = "crane_control"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"crane_control.dashboard": ["static/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/params", glob("../params/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Crane control maintainers",
    maintainer_email="maintainers@crane-control.dev",
    description="Overhead crane control laws, controller node, CSV logger and hardware driver.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller = crane_control.controller_node:main",
            "apdsmc = crane_control.controller_node:main_apdsmc",
            "logger = crane_control.logger_node:main",
            "driver = crane_control.driver_node:main",
            "bringup = crane_control.bringup:main",
            "dashboard = crane_control.dashboard.node:main",
        ]
    },
)
