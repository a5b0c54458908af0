from setuptools import find_packages, setup

package_name = "bite_transfer_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", ["config/feeding_graph.yaml", "config/web_app.yaml"]),
        ("share/" + package_name + "/launch", ["launch/feeding.launch.py"]),
    ],
    package_data={"bite_transfer_bringup.web": ["static/*"]},  # the page (web/static)
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Bite Transfer Maintainers",
    maintainer_email="maintainers@bite-transfer.dev",
    description="The bite-transfer command (run, nodes, bringup, bag, demo; verbs contributed by the other "
                "packages), the default feeding graph and its launch file.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "web_app = bite_transfer_bringup.nodes.web_app:main",
        ],
        # The command's verbs; other packages register theirs in the same group.
        "bite_transfer.verbs": [
            "run = bite_transfer_bringup.verbs.run:RunVerb",
            "nodes = bite_transfer_bringup.verbs.nodes:NodesVerb",
            "bringup = bite_transfer_bringup.verbs.bringup:BringupVerb",
            "bag = bite_transfer_bringup.verbs.bag:BagVerb",
            "demo = bite_transfer_bringup.verbs.demo:DemoVerb",
        ],
    },
)
