"""MuJoCo mobile-manipulation environments for the paper's pick task.

Map of the package (data flows top to bottom):

- ``robots/``: one module per robot, each building a ``RobotSpec`` (MJCF body with planar base
  joints, arm joint limits and home pose, GraspNet-axes end-effector site, head and gripper
  cameras): ``fetch`` (gymnasium-robotics MJCF + meshes, differential drive) and ``b1z1``
  (Unitree B1 + Z1 from published dimensions, holonomic). ``get_robot(name)``.
- ``scenes/``: ``objects`` (the generated 3-15 cm object library: primitives, mug, bottle,
  can, package, convex hulls in stable resting poses, each with a trimesh surface, and a fixed
  pool of instances per kind), ``generator`` (rooms, walls, 2-4 receptacles, obstacles,
  non-cluttered / cluttered episodes, robot start 1-2.5 m from the target), ``types`` (the
  plain ``Episode`` description and its bit-exact digest).
- ``episodes``: training seed range and the fixed, checksummed evaluation sets.
- ``model``: compiles a RobotSpec + Episode into one MuJoCo model and indexes it.
- ``depth`` and ``raster``: z-depth cameras without OpenGL (numba rasteriser by default,
  ``mj_multiRay`` ray casting as the exact reference), with intrinsics and OpenCV poses.
- ``ik``: damped least-squares IK on MuJoCo Jacobians.
- ``tasks/``: ``pick`` (``PickSim``: actions, kinematic / physics modes, observations, success
  at the grasp call via gamma.sim.tasks.success), ``grasps`` (annotated grasps of scene objects:
  gamma.perception.annotation, cached per pool instance; an analytic stand-in).
- ``env``: the Gymnasium environment; ``registration``: ids ``gamma/Pick-Fetch-v0`` and
  ``gamma/Pick-B1Z1-v0`` (registered on import of ``gamma.sim``).
- ``vector``: ``BatchedPickEnv``, E environments over worker processes with (E, ...) arrays.
- ``motion``: motion primitives shared by the planners and the solvability test (arm IK on a
  scratch state, grasp and pre-grasp solves, base pose candidates, the drive controller and
  the kinematic base model, collision tests of joint-space moves); ``robot_model``: the robot
  alone on an empty floor, the model an observation-only planner may hold of itself. The
  planners themselves (the privileged scripted one included) are in gamma.baselines.
- ``render``: third-person view beside the two depth images (the ``gamma render-episode``
  command, gamma.eval.render_episode, draws an episode with it).
"""

from gamma.sim.registration import ENV_IDS, register_envs

register_envs()

__all__ = ["ENV_IDS", "register_envs"]
