from setuptools import setup

package_name = 'bbh_system_tests'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='bbh developers',
    maintainer_email='bbh@example.org',
    description='System tests of the bbh node graph.',
    license='Apache-2.0',
    tests_require=['pytest'],
)
