"""Simulated NAO v5 and ASUS Xtion Pro in a World of Stairs (pybullet).

Modules:

* :mod:`robot_sim.model`: the URDF (written by ``model.urdf_gen``), ``JOINT_NAMES``,
  limits, the stand posture.
* :mod:`robot_sim.world`: a scenario's floor and patches as pybullet bodies.
* :mod:`robot_sim.nao`: ``NaoSim``, the in-process simulator (spawn, position
  motors, sensors, fall judge; ground truth for tests only).
* :mod:`robot_sim.camera`: ``XtionCamera`` (rendering + structured-light noise),
  ``ScenarioCamera`` / ``render_scenario_depth`` for arbitrary poses.
* :mod:`robot_sim.estimator`: camera pose from kinematics, IMU and leg odometry.
* :mod:`robot_sim.daemon` and :mod:`robot_sim.render_worker`: ``stairs sim serve``.
* :mod:`robot_sim.commands`: the ``stairs scenario`` and ``stairs sim`` subcommands.
"""
