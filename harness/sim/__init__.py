"""The simulated world: object assets, the bin scene, camera, grippers and one physical grasp attempt.

The only place that touches MuJoCo. Simulation state lives in :class:`harness.sim.scene.Scene`.
"""
