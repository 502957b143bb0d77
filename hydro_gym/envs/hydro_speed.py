"""HydroSpeed-v0: speed control of the Humaidi-Olewi (2009) pump-controlled hydraulic motor."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.core import TaskBatch
from hydro_gym.envs.render import EpisodeRenderer
from hydro_gym.envs.spec import OBS_BOUND, OBS_SIZE

__all__ = ["HydroSpeedEnv"]


class HydroSpeedEnv(gym.Env[npt.NDArray[np.float32], npt.NDArray[np.float32]]):
    r"""Drive a hydraulic motor to a reference speed by the voltage of the DC motor that sets the pump's swashplate.

    ## Description

    The plant of Humaidi & Olewi (2009), "Speed Control of Hydraulic Motor System with Swashplate
    DC-Controlled Pump": a DC motor turns the swashplate of a variable-displacement axial-piston pump
    (driven at a constant pump speed); the pump's flow, proportional to ``tan`` of the swashplate
    angle, drives a fixed-displacement hydraulic motor. The swashplate swings both ways, so the
    flow and the motor reverse. The state is the DC-motor current, the swashplate speed and angle,
    the pump pressure and the hydraulic-motor speed (eqs 26-30), with Karnopp stick-slip friction
    on both shafts, a +-15 deg swashplate stop and a drive current limit. The physics is in
    :mod:`hydro_gym.dynamics`; this class only holds spaces, randomness and rendering.

    The task is speed tracking: reach the reference fast with little overshoot (the paper's PID
    specification), across reversals, load-torque pulses and a randomised plant.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``; out-of-range actions are clipped (finite huge ones such as 1e308 too),
    NaN or infinite actions and wrong shapes raise ``ValueError``.

    | Num | Action            | Min | Max | Unit                          |
    |-----|-------------------|-----|-----|-------------------------------|
    | 0   | DC-motor voltage  | -1  | 1   | ``max_voltage`` V (24 V)      |

    ## Observation Space

    ``Box(-10, 10, (9,), float32)``; each entry is a physical value divided by its scale
    (:mod:`hydro_gym.envs.spec`, decoded by :func:`hydro_gym.envs.spec.decode`) and clipped
    to +-10.

    | Num | Observation                          | Scale        | Unit  |
    |-----|--------------------------------------|--------------|-------|
    | 0   | speed error, reference - motor speed | 120          | rad/s |
    | 1   | reference speed                      | 120          | rad/s |
    | 2   | hydraulic-motor speed                | 120          | rad/s |
    | 3   | swashplate angle                     | 0.2618 (15 deg) | rad |
    | 4   | swashplate speed                     | 10           | rad/s |
    | 5   | pump pressure                        | 5e6          | Pa    |
    | 6   | DC-motor current                     | 3            | A     |
    | 7   | time integral of the speed error     | 12           | rad   |
    | 8   | previous (clipped) action            | 1            | -     |

    The error integral is a rectangle-rule sum ``I += e dt`` of entry 0 after each step, held
    within +-120 rad (where its observation clips); it and the previous action give a policy what
    it needs to remove steady-state error under load.

    With real-drive ``conditions`` (``HydroSpeedReal-v0``, or the keyword on any id) the layout stays and
    entries 2-6 are the *measured* signals: noisy, the speed quantised, ``measurement_delay`` steps old.
    Entry 0 is the reference minus the measured speed and entry 7 its integral; entries 1 and 8 (the
    reference, the action given last) are known exactly. ``info`` keeps the true signals, and scoring uses them.

    ## Rewards

    With ``e`` the speed error [rad/s] against the reference held during the step, ``d`` the
    direction of travel (sign of the last reference change; at the start of an episode the sign of
    reference minus initial speed), ``a`` the clipped action, ``a'`` the previous one and
    ``S = 120`` rad/s:

    ``r = -(w_error min(|e|/S, 2) + w_overshoot min(max(0, -d e)/S, 2) + w_action a^2 + w_action_change (a - a')^2)``

    ``max(0, -d e)`` is the overshoot, the speed beyond the reference in the direction of travel;
    it is penalised on top of the plain error term, so overshooting costs ``w_error + w_overshoot``
    per unit and falling short costs ``w_error``. Every reward lies in
    ``[-(2 w_error + 2 w_overshoot + w_action + 4 w_action_change), 0]`` (``[-4.05, 0]`` by default).

    Two more terms, zero in v0 and weighted in ``HydroSpeed-v1``, are subtracted:
    ``w_precision (|e| / (|e| + precision_scale))``, steep near zero error (slope
    ``w_precision / precision_scale`` against ``w_error / 120``), and ``w_action_rate |a - a'|``, an
    L1 action-rate cost (a dither costs every step, a single pulse once); the bound grows by
    ``w_precision + 2 w_action_rate``. v1's weights are in
    :data:`hydro_gym.envs.config.VERSIONS` (``[-23.15, 0]``).

    One more, zero in v0 and v1 (a keyword for reward design, not a version's default), is
    ``w_peak_overshoot`` times the growth of the peak overshoot as a fraction of the step
    (:func:`hydro_gym.envs.reward.peak_growth`: the step is the distance from the speed to the set
    value when it was set, at least 10 rad/s): a step response pays ``w_peak_overshoot`` times its
    overshoot metric (``overshoot_pct / 100``, at most 2) once, while the plain overshoot term pays
    for every step beyond the set value. The bound grows by ``2 w_peak_overshoot``.

    ## Starting State

    Each reset draws, from ``self.np_random``:

    * the plant: pump speed uniform in ``pump_speed_range`` and bulk modulus uniform in
      ``bulk_modulus_range`` (domain randomisation; the nominal 183.3 rad/s and 1.45 GPa without);
    * the reference: magnitude uniform in ``reference_range`` (20-80 rad/s: every plant in the
      default ranges reaches 80 rad/s; the slowest pump, 150 rad/s, holds 89.3 rad/s at full
      stroke against a 5 N m load, ``tests/test_env.py::test_default_references_are_reachable``),
      random sign; with probability ``reference_change_prob`` a second, independent reference from a time
      uniform in [0.3, 0.7] of the episode (half of them reversals); with probability
      ``moving_reference_prob`` (default 0) a moving reference instead: half of them a ramp from the starting
      speed to the drawn reference over U(0.2, 1.5) s, half a sine about it (amplitude U(0.05, 0.4) of the
      largest reference, frequency U(0.1, 1) Hz, random phase; within ``reference_range`` in magnitude);
    * the load: with probability ``load_prob`` (0.5; 0 without domain randomisation) one rectangular
      load-torque pulse like the paper's Fig 9, random sign, magnitude uniform in [0.2, 1]
      ``max_load_torque`` (5 N m), start uniform in [0.2, 0.6] and width in [0.1, 0.3] of the episode;
    * the initial state: at rest, or with probability ``moving_start_prob`` settled (an
      equilibrium of the plant, held by its holding voltage, which is the previous action) at a
      speed with random sign and magnitude uniform in ``reference_range``.

    ``reset(options=...)`` fixes any of them for scripted evaluation: ``reference`` (rad/s, a
    number or a callable of time [s]), ``load_torque`` (N m, a number or a callable of time),
    ``initial_state`` (``[i, w_sw, theta, P, w_m]`` in SI, within the swashplate stop and the observation
    box, else ``ValueError`` naming the signal; the previous action is then 0),
    ``pump_speed`` (rad/s) and ``bulk_modulus`` (Pa). Unknown keys raise ``ValueError``.

    ## Episode End

    * Truncation: after ``episode_seconds`` of plant time (``ceil(episode_seconds / dt)`` steps,
      400 by default), on the env's own clock. The id is registered without a ``TimeLimit``, so
      ``gymnasium.make``, ``gymnasium.make_vec`` (every vectorization mode) and rl-zoo3's
      ``--env-kwargs`` give that episode length for any ``episode_seconds`` and ``dt``.
    * Termination: only on a fault, a non-finite plant state (never observed; the 10^5-step
      test in ``tests/test_vector_env.py`` checks it), with reward ``-reward_bound``.
    * A ``step()`` after the end without ``reset()`` runs the plant on and warns once per episode
      (``gymnasium.logger.warn``, as Gymnasium's CartPole does); the vector env resets such rows itself.

    ## Information

    ``info`` carries, in SI units, after each step: the plant state ``current`` [A],
    ``swash_speed`` [rad/s], ``swash_angle`` [rad], ``pressure`` [Pa], ``motor_speed`` [rad/s]
    at ``time`` [s] (the true values, whatever the sensors); the ``reference`` [rad/s] and
    ``load_torque`` [N m] from ``time`` on (held over the next step); the ``voltage`` [V] applied
    during the step just taken (at reset: the holding voltage of the initial state; with an
    actuator delay, the voltage of the action given ``actuator_delay`` steps before); and the
    episode's ``pump_speed`` [rad/s] (with pump drift, the speed during the step just taken) and
    ``bulk_modulus`` [Pa].

    ## Arguments

    ```python
    import gymnasium as gym
    import hydro_gym

    env = gym.make("HydroSpeed-v0", domain_randomization=False)
    env = gym.make("HydroSpeed-v0", dt=0.01, episode_seconds=4.0)  # 400 steps of 10 ms
    env = gym.make("HydroSpeed-v0", plant_model="listing")  # the paper's Appendix II model
    envs = gym.make_vec("HydroSpeed-v0", num_envs=4096)  # the native HydroSpeedVectorEnv
    ```

    Args:
        max_voltage: DC-motor voltage [V] at action +-1.
        max_current: drive current limit [A]; the drive lowers its voltage so the armature current
            never exceeds it (the paper notes the drive circuit bounds the current). ``inf`` gives
            the paper's ideal voltage source.
        dt: control period [s]; the plant takes ``ceil(dt / 1.25 ms)`` RK4 sub-steps per period.
        episode_seconds: episode length [s].
        domain_randomization: draw the pump speed and bulk modulus per episode (without it the nominal
            plant, and no random load pulse unless ``load_prob`` is given).
        pump_speed_range: ``(low, high)`` pump speed [rad/s]; covers the paper's perturbed 250 rad/s.
        bulk_modulus_range: ``(low, high)`` bulk modulus [Pa]; covers the paper's perturbed 5 GPa.
        pump_speed: a fixed pump speed [rad/s] (wins over randomisation).
        bulk_modulus: a fixed bulk modulus [Pa] (wins over randomisation).
        params: the base :class:`~hydro_gym.params.PlantParams` (the paper's listing values by
            default); its ``max_current_a`` is replaced by ``max_current``. Table 1's DC-motor
            damping ``B_d = 1.43`` N m s/rad (the default is the listing's 1.43e-3, see
            ``docs/MODEL.md``, discrepancy 8) is
            ``params=PlantParams(motor_viscous_nm_s_per_rad=1.43)``.
        plant_model: which model of the paper the kernel computes: ``"equations"`` (eqs 26-30 of
            the text, with Karnopp stick-slip and an inelastic stop) or ``"listing"`` (the
            paper's Appendix II s-function as printed, with which its figures were computed:
            ``S2`` damping on the swashplate speed, flow linear in the angle, the motor's Coulomb
            friction on the swashplate, explicit ``sgn`` friction that chatters, a stop decided by
            the current's sign; ``docs/MODEL.md``, "The listing's model"). ``None`` (default)
            keeps ``params.model`` (``"equations"`` for the default plant). Under ``"listing"``
            the ``swash_speed`` observation is the listing's speed *state*, which keeps
            integrating while the plate is held on the stop.
        reference_range: ``(low, high)`` magnitude of the drawn references [rad/s].
        moving_start_prob: probability of a settled, moving start.
        reference_change_prob: probability of one mid-episode reference change.
        moving_reference_prob: probability of a ramp or sine reference instead of the steps (default 0).
        load_prob: probability of one load-torque pulse (default 0.5, and 0 with
            ``domain_randomization=False``: a scripted episode has no load pulse it did not ask for).
        max_load_torque: largest load-pulse magnitude [N m].
        w_error: weight of the speed-error term.
        w_overshoot: extra weight of the overshoot term.
        w_action: weight of the control-effort term ``a^2``.
        w_action_change: weight of the action-change term ``(a - a')^2``.
        w_precision: weight of the precision term ``|e| / (|e| + precision_scale)`` (v0: 0).
        precision_scale: width of the precision term [rad/s].
        w_action_rate: weight of the L1 action-rate term ``|a - a'|`` (v0: 0).
        w_peak_overshoot: weight of the growth of the peak overshoot as a fraction of the step
            (v0, v1: 0; see Rewards).
        conditions: the real-drive conditions, a :class:`hydro_gym.conditions.Conditions` or a dict of
            its fields (all off by default; ``HydroSpeedReal-v0``: :data:`hydro_gym.envs.config.REAL_DRIVE`):
            white noise on each measured signal [SI std], the speed quantised to ``speed_quantum`` [rad/s],
            ``measurement_delay`` and ``actuator_delay`` [control steps], the pump's sag under load
            ``pump_sag`` [1/(N m)] and random walk ``pump_walk`` [rad/s per sqrt(s)] within
            ``pump_walk_bound`` [rad/s]; ``randomize=True`` draws each episode's levels in ``[0, level]``.
            Every draw comes from a key hashed from the episode's own draws, so the conditions take no
            number from ``np_random``, and a vector env's row equals a single env seeded alike.
        render_mode: ``None``, ``"rgb_array"`` (a 640x480 image of the episode so far: speed
            against reference, swashplate angle, pressure, voltage; a few ms per frame) or
            ``"human"`` (the same picture in a window, paced to real time).
            ``metadata["render_fps"]`` is ``1 / dt``: one frame per step, so a ``RecordVideo``
            file plays in real time.

    Every bad value raises ``ValueError`` naming the keyword.

    ## Version History

    * v0: initial release (hydro_gym 0.1.0). Since 0.2.0 the id is registered without Gymnasium's
      ``TimeLimit`` (the env truncates on its own clock, as it always did): episodes, rewards and
      observations are unchanged for the default keywords, and non-default ``episode_seconds``
      or ``dt`` now give ``ceil(episode_seconds / dt)`` steps instead of a silent 400.
      The keyword ``plant_model`` selects the paper's Appendix II model; the default
      plant, and so every default episode, is unchanged.
    * v1 (hydro_gym 0.3.0): the same plant, episodes and observation as v0; the reward adds the
      precision term (``w_precision=1``, ``precision_scale=0.1`` rad/s) and the L1 action-rate term
      (``w_action_rate=0.05``), and overshoot costs 11x the plain error (``w_overshoot=10``). v0 is
      registered unchanged: its keywords default to zero for the new terms, which it never evaluates.
    * hydrospeed-gym 0.5.0, every id: ``domain_randomization=False`` no longer draws a hidden load pulse
      (``load_prob`` now defaults to 0 without randomisation; ``load_prob=0.5`` gives the old episodes).
      The default episodes (randomised) are unchanged.
    * HydroSpeedReal-v0 (hydrospeed-gym 0.5.0): v1's reward and plant with the real drive's conditions on
      (:data:`hydro_gym.envs.config.REAL_DRIVE`: 1 % sensor noise, a 1024-line encoder's quantum, one
      step of computation delay, a pump that sags 1 % per N m of load and wanders within 5 rad/s). The
      keyword ``conditions`` exists on every id; v0 and v1 keep every level at 0 and compute exactly what
      they did before it (a fingerprint test of seeded rollouts holds them to it).
    * hydrospeed-gym 0.8.0, every id: the keyword ``moving_reference_prob`` (off by default: every registered id
      draws and computes exactly what it did; on, an episode consumes 23 draws, not 16).
    """

    # render_fps is one frame per control period, 1 / dt (200 at the default 5 ms), set per instance
    # below: Gymnasium's RecordVideo captures a frame after every step and writes them at
    # metadata["render_fps"], so the video plays in real time for any dt
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 200.0}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.config = TaskConfig.from_kwargs(kwargs)
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), dtype=np.float32)
        self.reward_range = (-self.config.reward_bound, 0.0)
        self._task = TaskBatch(self.config, 1)
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.dt}
        self._renderer = (
            None
            if render_mode is None
            else EpisodeRenderer(render_mode, self.config.episode_seconds, self.config.max_voltage)
        )
        self._history = None if self._renderer is None else self._renderer.history
        self._needs_reset = True
        self._ended = False  # the episode returned terminated or truncated
        self._warned = False  # stepping past the end was warned about, once per episode

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.config.dt

    @property
    def max_episode_steps(self) -> int:
        """Steps per episode, ``ceil(episode_seconds / dt)``."""
        return self.config.n_steps

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Start an episode; see the class docstring for the draws and the ``options`` keys."""
        super().reset(seed=seed)
        self._task.reset(self.np_random, options)
        self._needs_reset = False
        self._ended = self._warned = False
        info = self._task.info_row(0)
        if self._renderer is not None:
            self._renderer.reset(info)
        return self._task.obs[0].copy(), info

    def step(self, action: npt.ArrayLike) -> tuple[npt.NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        """Apply ``action * max_voltage`` for one control period ``dt``."""
        if self._needs_reset:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._ended and not self._warned:  # as Gymnasium's own envs (CartPole) do: once, then carry on
            gym.logger.warn(
                "step() called after the episode returned terminated or truncated = True without reset(); "
                "the plant runs on past the episode's end (call reset() to start a new one)"
            )
            self._warned = True
        task = self._task
        r, terminated, truncated = task.step_single(action)
        if terminated or truncated:
            self._ended = True
        info = task.info_row(0)
        if self._renderer is not None:
            self._renderer.step(info, terminated or truncated)
        return task.obs[0].copy(), r, terminated, truncated, info

    def render(self) -> npt.NDArray[np.uint8] | None:
        """Plot the episode so far (``rgb_array``: return the 480x640 RGB image; ``human``: update the window).

        ``human`` also updates the window during ``step`` (paced to real time, at most 30 redraws
        per second); see :mod:`hydro_gym.envs.render`.
        """
        if self._renderer is None:
            gym.logger.warn('render() without a render_mode; make the env with render_mode="rgb_array" or "human"')
            return None
        return self._renderer.render()

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
        super().close()
