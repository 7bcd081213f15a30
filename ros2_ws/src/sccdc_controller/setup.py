from glob import glob

from setuptools import find_packages, setup

package_name = "sccdc_controller"


def files(pattern: str) -> list[str]:
    """Files the package installs; none found is an error, never a silently incomplete install."""
    found = sorted(glob(pattern))
    if not found:
        raise SystemExit(f"setup.py: no files match {pattern!r} inside the package")
    return found


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", files("launch/*.launch.py")),
        # the example configs and models live in the package (the repository's config/ is a
        # link to them), so a copy of the package into another workspace installs them too
        ("share/" + package_name + "/config", files("config/*.yaml")),
        ("share/" + package_name + "/config/models", files("config/models/*.xml")),
        ("share/" + package_name + "/config/dds", files("config/dds/*.xml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="sccdc developers",
    maintainer_email="sccdc@example.invalid",
    description="State constraint control with disturbance compensation: core, nodes and CLI.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sccdc = sccdc_controller.cli:main",
            "eso_node = sccdc_controller.nodes.eso_node:main",
            "controller_node = sccdc_controller.nodes.controller_node:main",
            "recorder_node = sccdc_controller.nodes.recorder_node:main",
            "composed = sccdc_controller.nodes.composed:main",
            "supervisor_node = sccdc_controller.nodes.supervisor_node:main",
        ],
    },
)
