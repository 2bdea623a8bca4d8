"""The Honeypot Ambush (Nguyen et al., IEEE Access 2019): UAV decoys that learn by regret
matching with a discount to lure networked attackers into a honeypot. Everything of it is
here: the world (its dynamics, geometry and sensing, with their compiled kernels), the
decoy's learner (its kernels compiled), the parameters, the metrics, the in-process batch
runner, Table 1 and the figures; the plug-in is :data:`scenario.SCENARIO`."""
