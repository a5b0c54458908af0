from glob import glob

from setuptools import find_packages, setup

package_name = "bite_transfer_planner"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["models/*.pt"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Bite Transfer Maintainers",
    maintainer_email="maintainers@bite-transfer.dev",
    description="Comfort- and efficiency-aware bite-transfer planner and the planner node.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner = bite_transfer_planner.nodes.planner_node:main",
            # benchmarks (print figures): bite-transfer run bite_transfer_planner bench_plan
            "bench_sampling = bite_transfer_planner.bench.sampling:main",
            "bench_comfort = bite_transfer_planner.bench.comfort:main",
            "bench_plan = bite_transfer_planner.bench.plan:main",
            "bench_service = bite_transfer_planner.ros.bench_service:main",
        ],
        # verbs of the bite-transfer command (bite_transfer_bringup discovers them)
        "bite_transfer.verbs": [
            "sample = bite_transfer_planner.cli.sample:SampleVerb",
            "plan = bite_transfer_planner.cli.plan:PlanVerb",
            "evaluate = bite_transfer_planner.cli.evaluate:EvaluateVerb",
            "constraints = bite_transfer_planner.cli.constraints:ConstraintsVerb",
        ],
    },
)
