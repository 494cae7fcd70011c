from setuptools import find_packages, setup

package_name = 'bbh_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='bbh developers',
    maintainer_email='bbh@example.org',
    description='Generic controller node (controllers from the bbh.controllers entry points, run-time switching) and the hopper state estimator node.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'controller_node = bbh_control.controller_node:main',
            'estimator_node = bbh_control.estimator_node:main',
        ],
    },
)
