"""kmdkl_racing: KM-DKL opponent prediction and MPCC overtaking for 1/10-scale racecars.

The subpackages here are ROS-free. In a catkin workspace the generated message module
(`kmdkl_racing.msg`) lives in the devel/install space; extend_path merges both locations.
"""
from pkgutil import extend_path

__path__ = extend_path(__path__, __name__)
