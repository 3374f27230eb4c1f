# rosdep rules for the dependencies of kmdkl_racing that have no key in ros/rosdistro
# (checked against rosdistro 8468e88, 2026-08-22). Every rule installs from PyPI; the versions the
# code is tested with are pinned in requirements-car.txt (the cars) and requirements.txt
# (development), which `pip install -r` applies afterwards. rosdep checks a pip rule by the
# package's name only, so a torch installed beforehand (NVIDIA's Jetson wheel) satisfies
# python3-torch-pip: rosdistro's python3-torch has no rule for Ubuntu focal.
#
# Use it (docs/operations/installing.md):
#   echo "yaml file://$PWD/rosdep/kmdkl_racing.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/10-kmdkl_racing.list
#   rosdep update && rosdep install --from-paths . --ignore-src -y
# A file under sources.list.d that sorts before 20-default.list is searched first.
python3-gpytorch-pip:
  debian:
    pip:
      packages: [gpytorch]
  ubuntu:
    pip:
      packages: [gpytorch]
# gtsam's Python wrapper: PyPI has wheels for x86_64 only; on the Jetson (aarch64) build it from
# source first (docs/operations/installing.md), which this rule then finds installed.
python3-gtsam-pip:
  debian:
    pip:
      packages: [gtsam]
  ubuntu:
    pip:
      packages: [gtsam]
python3-torch-pip:
  debian:
    pip:
      packages: [torch]
  ubuntu:
    pip:
      packages: [torch]
