from pathlib import Path

from setuptools import find_packages, setup

XML = (Path(__file__).resolve().parent / "package.xml").read_text()
PACKAGE = "sim_node"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools", "railmpc-core"],
    zip_safe=True,
    maintainer="railmpc maintainers",
    maintainer_email="railmpc@example.org",
    description=XML.split("<description>")[1].split("</description>")[0],
    license="MIT",
    entry_points={
        "console_scripts": ["sim = sim_node.node:main"],
    },
)
