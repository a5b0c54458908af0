from setuptools import find_packages, setup

package_name = "bite_transfer_core"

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
    maintainer="Bite Transfer Maintainers",
    maintainer_email="maintainers@bite-transfer.dev",
    description=("Node-free core of the bite-transfer stack: frames and constants, rigid transforms and the "
                 "pose metric, food/fork/mouth geometry, the Panda+fork PyBullet model."),
    license="Apache-2.0",
)
