from glob import glob

from setuptools import find_packages, setup

package_name = "bite_transfer_control"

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
    description=("F/T compensation, admittance control, trajectory following, safety watchdog, "
                 "feeding coordinator and the PyBullet fake hardware (library and nodes)."),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "fake_hardware = bite_transfer_control.nodes.fake_hardware:main",
            "ft_compensator = bite_transfer_control.nodes.ft_compensator:main",
            "admittance_controller = bite_transfer_control.nodes.admittance_controller:main",
            "trajectory_follower = bite_transfer_control.nodes.trajectory_follower:main",
            "watchdog = bite_transfer_control.nodes.watchdog:main",
            "feeding_coordinator = bite_transfer_control.nodes.feeding_coordinator:main",
            # benchmark (prints figures): bite-transfer run bite_transfer_control bench_fake_hardware
            "bench_fake_hardware = bite_transfer_control.ros.bench_fake_hardware:main",
        ],
    },
)
