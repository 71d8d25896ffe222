# Traffic-element branch where the data ships traffic-element GT (topomask.harness.resolvers.ships_traffic_elements):
# on for the OpenLane-V2 release (Subset A), off on Argoverse 2 logs (their maps have none, as the paper notes for
# its new splits) and on the synthetic world (whose traffic elements are opt-in: te=on). recipe=paper selects it.
# Off, it hashes and trains exactly as te=off; on, exactly as te=on.
defaults:
  - "on"
  - _self_
enabled: ${topomask_ships_traffic_elements:${data.source}}
