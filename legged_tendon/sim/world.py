"""N replicated Newton worlds of one floating-base robot, with foot contact sensing.

Shared by the RL environment and the workbench's multiple-shooting replay. Stepping is in place
(``solver.step(s, s, ...)``) so the torch/warp views below stay valid; the substep loop takes a
callback that writes ``joint_f`` (the actuator chain), and the whole control step can be captured
as a CUDA graph (or a Warp CPU graph).

Layout per world: joint_q = base position (3, m) + quaternion xyzw (4) + D joints (rad);
joint_qd = base linear velocity (3, m/s, world frame, COM) + angular velocity (3, rad/s) + D joints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})  # no gradients are taken through these kernels

SOLVERS = ("mujoco", "featherstone", "xpbd")


@dataclass(frozen=True)
class SimSettings:
    """Physics settings.

    Attributes:
        control_dt: control period, s (physics substep physics_dt = control_dt / substeps).
        substeps: physics substeps per control step.
        solver: "mujoco" (SolverMuJoCo, the default and the only one that stands at dt 5 ms),
            "featherstone" or "xpbd" (need dt around 1 ms).
        iterations, ls_iterations: MuJoCo solver iterations.
        njmax, nconmax: MuJoCo constraint/contact capacity per world.
        cone: "pyramidal" or "elliptic" friction cone.
        integrator: MuJoCo integrator ("implicitfast", "euler").
        warn_linesearch: let MuJoCo-Warp print "linesearch iterations limit reached" from inside its kernel.
            Off by default: with ls_iterations = 10 a few worlds hit the limit on hard contact steps and the
            solver goes on with the best step found (the world's overflow flag is still set in
            ``solver.mjw_data``); the print carries no world id and floods long runs.
        deterministic: run-to-run reproducible MuJoCo-Warp stepping on the GPU (contacts sorted, constraint
            rows in canonical order, invariant atomic reductions; slower). Off by default: the contact slots
            come from atomic counters, so two identical runs differ by rounding that contact dynamics amplify.
            Used where two runs must be compared (``scripts/check_step.py``). No effect on the CPU, which is
            deterministic anyway, or with the other solvers.
    """

    control_dt: float = 0.02
    substeps: int = 4
    solver: str = "mujoco"
    iterations: int = 10
    ls_iterations: int = 10
    njmax: int = 80
    nconmax: int = 40
    cone: str = "pyramidal"
    integrator: str = "implicitfast"
    warn_linesearch: bool = False
    deterministic: bool = False

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"sim.solver: expected one of {SOLVERS}, got {self.solver!r}")
        if not (self.control_dt > 0 and isinstance(self.substeps, int) and self.substeps >= 1):
            raise ValueError(f"sim: control_dt must be > 0 s and substeps an integer >= 1, got control_dt="
                             f"{self.control_dt}, substeps={self.substeps!r}")

    @property
    def physics_dt(self) -> float:
        """Physics substep, s."""
        return self.control_dt / self.substeps


class RobotWorlds:
    """Newton model, solver, state and views for ``num_envs`` copies of a robot.

    Args:
        mjcf: path of the robot's MJCF (its floor geom, named ``floor_name``, is ignored).
        num_envs: number of worlds.
        default_joint_q: (D,) default joint angles, rad.
        base_height: initial base height, m.
        settings: physics settings.
        device: Warp device.
        foot_bodies: body label patterns of the feet (contact sensing).
        floor_name: name of the MJCF floor geom to ignore (the scene adds one ground plane).
        ground_friction: friction coefficient of the ground plane (None: Newton's default).
        builtin_pd: (stiffness N*m/rad, damping N*m*s/rad) to hold the default pose with Newton's own
            implicit joint PD (MuJoCo position actuators) instead of joint_f: a physics-only baseline.
    """

    def __init__(self, mjcf: str | Path, num_envs: int, default_joint_q: np.ndarray, base_height: float,
                 settings: SimSettings = SimSettings(), device: Any = None,
                 foot_bodies: tuple[str, ...] = ("*left_foot", "*right_foot"), floor_name: str = "floor",
                 ground_friction: float | None = None, builtin_pd: tuple[float, float] | None = None):
        import newton
        from newton.sensors import SensorContact

        self.newton = newton
        self.settings = settings
        self.num_envs = num_envs
        self.device = wp.get_device(device)
        robot = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(robot)
        robot.add_mjcf(str(mjcf), ignore_names=[floor_name], enable_self_collisions=False)
        self.dofs = robot.joint_dof_count - 6
        self.coords = robot.joint_coord_count
        if len(default_joint_q) != self.dofs:
            raise ValueError(f"default_joint_q: expected {self.dofs} entries, got {len(default_joint_q)}")
        self.joint_names = [lbl.rsplit("/", 1)[-1] for lbl in robot.joint_label[1:]]
        self.body_names = [lbl.rsplit("/", 1)[-1] for lbl in robot.body_label]
        robot.joint_q[:3] = [0.0, 0.0, float(base_height)]
        robot.joint_q[3:7] = [0.0, 0.0, 0.0, 1.0]
        robot.joint_q[7:] = [float(x) for x in default_joint_q]
        if builtin_pd is not None:
            from newton import JointTargetMode

            for i in range(6, robot.joint_dof_count):
                robot.joint_target_mode[i] = int(JointTargetMode.POSITION)
                robot.joint_target_ke[i] = float(builtin_pd[0])
                robot.joint_target_kd[i] = float(builtin_pd[1])
            robot.joint_target_q[7:] = [float(x) for x in default_joint_q]
        self.robot_mass = float(sum(robot.body_mass))
        scene = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(scene)
        scene.replicate(robot, num_envs)
        ground_cfg = None
        if ground_friction is not None:  # MuJoCo combines geom frictions by max: keep the ground lowest
            ground_cfg = newton.ModelBuilder.ShapeConfig(mu=float(ground_friction))
        scene.add_ground_plane(cfg=ground_cfg)
        self.model = scene.finalize(device=self.device)
        self.solver = self._make_solver()
        self.state = self.model.state()
        self.control = self.model.control()
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state)
        self.default_state_q = wp.clone(self.state.joint_q)
        self.contacts = None
        self.sensor = None
        self.observables = None
        if settings.solver == "mujoco":
            pipe = newton.CollisionPipeline(self.model, rigid_contact_max=self.solver.get_max_contact_count(),
                                            soft_contact_max=0)
            self.contacts = pipe.contacts()
            self.sensor = SensorContact(self.model, sensing_bodies=list(foot_bodies))
            self.observables = self.solver.observables(kinds=self.sensor.solver_observable_kinds, contacts=self.contacts)
        else:  # Newton collision pipeline feeds the maximal-coordinate solvers
            self._pipe = newton.CollisionPipeline(self.model)
            self.contacts = self._pipe.contacts()
        n, D = num_envs, self.dofs
        self.joint_q = self.state.joint_q.reshape((n, self.coords))
        self.joint_qd = self.state.joint_qd.reshape((n, D + 6))
        self.q = self.joint_q[:, 7:]
        self.qd = self.joint_qd[:, 6:]
        self.joint_f = self.control.joint_f.reshape((n, D + 6))[:, 6:]
        self.foot_force = wp.zeros((n, len(foot_bodies)), dtype=float, device=self.device)
        self.num_feet = len(foot_bodies)

    def _make_solver(self):
        s = self.settings
        solvers = self.newton.solvers
        if s.solver == "mujoco":
            solver = solvers.SolverMuJoCo(self.model, solver="newton", integrator=s.integrator, cone=s.cone,
                                          iterations=s.iterations, ls_iterations=s.ls_iterations, njmax=s.njmax,
                                          nconmax=s.nconmax,
                                          deterministic=wp.DeterministicMode.RUN_TO_RUN if s.deterministic else None)
            mjw = getattr(solver, "mjw_model", None)
            if mjw is not None and not s.warn_linesearch:
                from mujoco_warp import OverflowType  # the kernels read the mask when they are built (first step)

                mjw.opt.warn_overflow = int(mjw.opt.warn_overflow) & ~int(OverflowType.LS_ITERATIONS)
            return solver
        if s.solver == "featherstone":
            return solvers.SolverFeatherstone(self.model)
        return solvers.SolverXPBD(self.model)

    # ------------------------------------------------------------------ stepping
    def step(self, pre_substep: Callable[[], None] | None = None) -> None:
        """One control step: ``substeps`` physics steps, ``pre_substep`` before each (writes joint_f),
        then foot forces. Host-sync-free; call inside ``wp.ScopedCapture`` to build a graph."""
        s = self.settings
        for i in range(s.substeps):
            if pre_substep is not None:
                pre_substep()
            last = i == s.substeps - 1
            if s.solver == "mujoco":
                self.solver.step(self.state, self.state, self.control, self.contacts, s.physics_dt,
                                 observables=self.observables if last else None)
            else:
                self.state.clear_forces()
                self._pipe.collide(self.state, self.contacts)
                self.solver.step(self.state, self.state, self.control, self.contacts, s.physics_dt)
        self.update_foot_forces()

    def update_foot_forces(self) -> None:
        """Normal (world z) contact force per foot, N, into ``foot_force`` (zeros without a sensor)."""
        if self.sensor is None:
            return
        self.sensor.update(self.state, self.contacts, observables=self.observables)
        wp.launch(_foot_z_kernel, dim=self.num_envs * self.num_feet, inputs=[self.sensor.total_force, self.num_feet],
                  outputs=[self.foot_force], device=self.device)

    # ------------------------------------------------------------------ resets
    def reset_worlds(self, world_mask: wp.array) -> None:
        """Re-initialise the solver for the masked worlds after their joint_q/joint_qd were written.

        ``world_mask``: bool array of length num_envs (+1 padding entry is added internally)."""
        import newton

        if self.settings.solver == "mujoco":
            self.solver.reset(self.state, world_mask=world_mask, flags=newton.StateFlags.NONE)
        newton.eval_fk(self.model, self.state.joint_q, self.state.joint_qd, self.state, mask=world_mask)


@wp.kernel
def _foot_z_kernel(total: wp.array(dtype=wp.vec3), nfeet: int, out: wp.array2d(dtype=float)):
    i = wp.tid()
    out[i // nfeet, i % nfeet] = total[i][2]
