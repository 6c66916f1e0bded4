"""recorder: MCAP recorder node (executable `record`), offline analyser and replay of railmpc runs."""

from setuptools import find_packages, setup

PACKAGE = "recorder"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    package_data={PACKAGE: ["*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=[
        "setuptools",
        "railmpc-core",
        "numpy",
        "scipy",
        "matplotlib",
        "pyyaml",
        "mcap",
        "mcap-ros2-support",
    ],
    zip_safe=True,
    maintainer="railmpc maintainers",
    maintainer_email="railmpc@example.org",
    description="railmpc recorder, analyser and replay",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "record = recorder.record_node:main",
            "replay = recorder.replay:main",
        ],
        "railmpc.cli_commands": [
            "analyse = recorder.cli:register_analyse",
            "replay = recorder.cli:register_replay",
        ],
    },
)
