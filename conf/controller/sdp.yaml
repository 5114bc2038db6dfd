# @package _global_
# The shortest-path SDP's causal policy (docs/sdp.md): hev simulate cycle=NAME controller=sdp [driver.* sdp.*].
# Its parameters live under `driver` and `sdp` (schema: hevems_cli.configs.sdp); only the controller's name is set here.
controller:
  name: sdp
