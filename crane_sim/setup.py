from setuptools import find_packages, setup

package_name = "crane_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Crane control maintainers",
    maintainer_email="maintainers@crane-control.dev",
    description="Overhead crane plant model, simulator node and testbed emulator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim = crane_sim.sim_node:main",
            "fake_testbed = crane_sim.fake_testbed:main",
        ]
    },
)
