"""kmdkl_racing: KM-DKL opponent prediction and MPCC overtaking for 1/10-scale racecars.

The package is layered; each layer imports only from the layers below it (checked by
test/base/test_layers.py, imports inside functions included; the nodes in scripts/ sit beside
ros/ and session/ and never import apps or cli):

    cli.py                          the `kmdkl-racing` command: dispatches to apps
    apps/                           race, generate, train, make-models, evaluate, demo: the
                                    commands, on the session and the rooms
    session/                        a simulated race: the world, each car's senses and control
                                    loop (the loop mpcc_node runs), its typed result
    ros/                            message conversions, markers, topic names, node settings,
                                    the node kit
    estimation/ prediction/ control/  the rooms: each uses the layers below, never another room
    data/                           datasets and bags as arrays (storage only)
    sim/                            physics, contacts, sensor models, drive profiles
    base (the modules here)         track, vehicle, vehicle_state, measurements, trajectory,
                                    metrics, config_files, errors, paths, timing

Everything is ROS-free except ros/ (which needs the generated messages). In a catkin
workspace the generated message module (`kmdkl_racing.msg`) lives in the devel/install
space; extend_path merges both locations.
"""
import os
from pkgutil import extend_path

# One OpenBLAS thread unless asked otherwise, set before numpy is loaded (the command line, the
# headless race, the benchmarks import this package first): multi-threaded, numpy 1.24's
# OpenBLAS (the cars' pin) took ~170 ms instead of 0.2 ms for the MPCC's 13 small
# eigen-decompositions on a busy machine. The ROS nodes get it from the launch files.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__path__ = extend_path(__path__, __name__)
