from pathlib import Path

from setuptools import find_packages, setup

XML = (Path(__file__).resolve().parent / "package.xml").read_text()
PACKAGE = "controller_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    package_data={PACKAGE: ["data/*.dbc"]},
    install_requires=["setuptools", "railmpc-core", "numpy", "python-can", "cantools"],
    zip_safe=True,
    maintainer="railmpc maintainers",
    maintainer_email="railmpc@example.org",
    description=XML.split("<description>")[1].split("</description>")[0],
    license="MIT",
    entry_points={
        "console_scripts": [
            "controller = controller_node.node:main",
            "can_actuator_sim = controller_node.can_actuator_sim:main",
            "can_pty_link = controller_node.pty_can:main",
        ],
        "railmpc.actuator_drivers": [
            "topic = controller_node.drivers.topic:TopicDriver",
            "null = controller_node.drivers.null:NullDriver",
            "can = controller_node.drivers.can:CanDriver",
        ],
    },
)
