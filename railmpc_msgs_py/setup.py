from setuptools import find_packages, setup

PACKAGE = "railmpc_msgs_py"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools", "railmpc-core", "numpy"],
    zip_safe=True,
    maintainer="railmpc maintainers",
    maintainer_email="railmpc@example.org",
    description="The railmpc topic contract (names, QoS, types, units, validated conversions).",
    license="MIT",
)
