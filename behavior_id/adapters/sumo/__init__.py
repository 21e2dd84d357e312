"""SUMO through libsumo: the road network, the traffic and each vehicle's lane-change intent."""
