from glob import glob

from setuptools import find_packages, setup

package_name = "bite_transfer_perception"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Bite Transfer Maintainers",
    maintainer_email="maintainers@bite-transfer.dev",
    description="Food perception from RGB-D and mouth keypoint tracking (library and nodes).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "static_mouth = bite_transfer_perception.nodes.static_mouth:main",
            "food_perception = bite_transfer_perception.nodes.food_perception:main",
            "mouth_tracker = bite_transfer_perception.nodes.mouth_tracker:main",
        ],
    },
)
