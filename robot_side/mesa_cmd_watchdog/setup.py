"""ament_python / pip package of the robot-side watchdog (``colcon build`` or ``pip install .``)."""

from setuptools import setup

PACKAGE = "mesa_cmd_watchdog"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mesa-deploy maintainers",
    maintainer_email="maintainers@mesa-deploy.invalid",
    description="Robot-side cmd_vel watchdog for a TurtleBot3 driven by mesa-deploy",
    license="MIT",
    entry_points={"console_scripts": [f"{PACKAGE} = {PACKAGE}.node:main"]},
)
