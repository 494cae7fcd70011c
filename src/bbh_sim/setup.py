from setuptools import find_packages, setup

package_name = 'bbh_sim'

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
    description='Lock-step plant simulator node standing in for the BBH DAQ at the signal level.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim_node = bbh_sim.sim_node:main',
            'yost_emulator = bbh_sim.yost_emulator:main',
        ],
    },
)
