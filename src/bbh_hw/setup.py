from setuptools import find_packages, setup

package_name = 'bbh_hw'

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
    description='Hardware I/O node: DAQ volts and counts to SI state, valve commands to analog outputs, safety.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'hw_node = bbh_hw.hw_node:main',
        ],
    },
)
