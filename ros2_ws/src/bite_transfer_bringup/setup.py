from setuptools import find_packages, setup

package_name = "bite_transfer_bringup"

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
    description="The bite-transfer command (run, nodes; verbs contributed by the other packages).",
    license="Apache-2.0",
    entry_points={
        # The command's verbs; other packages register theirs in the same group.
        "bite_transfer.verbs": [
            "run = bite_transfer_bringup.verbs.run:RunVerb",
            "nodes = bite_transfer_bringup.verbs.nodes:NodesVerb",
        ],
    },
)
