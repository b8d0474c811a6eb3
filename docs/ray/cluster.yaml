# A Ray cluster for dct sweeps: one small head (the driver and the registry: runs land in
# /home/ray/dct/runs there) and CPU workers the autoscaler adds while cells wait and removes when idle.
# Run from the repository root:  ray up docs/ray/cluster.yaml   (README: "Running on a Ray cluster").
# The AWS provider is an example; any Ray cluster launcher provider (gcp, azure, kuberay) works alike.
# Ray 2.61 (what dct's tests cover; pyproject bounds it) turns token authentication on: every node and
# the driver need the same token. Create it once on the machine you run `ray up` from:
#   ray get-auth-token --generate        (writes ~/.ray/auth_token)
# file_mounts below copies it to every node, and the start commands name it (RAY_AUTH_TOKEN_PATH).
cluster_name: dct
max_workers: 16
idle_timeout_minutes: 10
upscaling_speed: 2.0

provider:
  type: aws
  region: eu-west-1
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

# Every node runs this image: Ray (the version must match on all nodes), Python 3.11, CPU only.
docker:
  image: rayproject/ray:2.61.0-py311-cpu
  container_name: ray_container
  pull_before_run: true

available_node_types:
  head:
    resources: {CPU: 0}          # no cells on the head: it drives the sweep and holds the registry
    node_config:
      InstanceType: m6i.large
      BlockDeviceMappings:        # the registry: logs of 1M-step runs are large
        - {DeviceName: /dev/sda1, Ebs: {VolumeSize: 200}}
  cpu_worker:
    min_workers: 0
    max_workers: 16
    resources: {}                 # CPUs detected: a node with 16 keeps 16 / --threads cells running
    node_config:
      InstanceType: c6i.4xlarge
      BlockDeviceMappings:        # a cell's run stays on its node only until it is shipped home
        - {DeviceName: /dev/sda1, Ebs: {VolumeSize: 50}}

head_node_type: head

# the checkout `ray up` runs from, on every node (cells import dct from it)
file_mounts:
  /home/ray/dct: .
  ~/.ray/auth_token: ~/.ray/auth_token   # the cluster's token (see the top of this file)
rsync_exclude: [".venv", "runs", "**/__pycache__"]

# the same packages as `make setup`: torch pinned and CPU-only, then dct with its Ray extra
setup_commands:
  - pip install --quiet torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
  - pip install --quiet -e '/home/ray/dct[ray]'

head_start_ray_commands:
  - ray stop
  - RAY_AUTH_MODE=token RAY_AUTH_TOKEN_PATH=~/.ray/auth_token ray start --head --port=6379 --num-cpus=0 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats

worker_start_ray_commands:
  - ray stop
  - RAY_AUTH_MODE=token RAY_AUTH_TOKEN_PATH=~/.ray/auth_token ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
