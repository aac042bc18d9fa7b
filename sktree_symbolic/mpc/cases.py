"""Case studies: systems with their MPC, ready to generate data and simulate."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .controller import NonlinearMPC
from .system import NonlinearSystem

__all__ = ["CaseStudy", "isothermal_cstr", "double_integrator", "exothermic_cstr", "van_de_vusse_cstr",
           "quadcopter"]


@dataclass(frozen=True)
class CaseStudy:
    """A system, its MPC and the settings of a closed-loop experiment.

    Parameters
    ----------
    name : str
        Name of the case study.
    system : NonlinearSystem
        Plant: dynamics and bounds.
    controller : NonlinearMPC
        The MPC whose control law is to be learned.
    setpoint : ndarray of shape (n_states,)
        Set point of the MPC.
    state_bounds : ndarray of shape (n_states, 2)
        Box of states to sample training data from (the MPC's state bounds).
    x0 : ndarray of shape (n_states,)
        Initial state of the closed-loop experiment.
    description : str
        Where the case comes from and which choices were made.
    dt : float, default=None
        Sampling period of the closed-loop experiment (the MPC's step).
    n_steps : int, default=None
        Number of control actions of the closed-loop experiment.
    u_prev0 : ndarray of shape (n_inputs,), default=None
        Input applied before the start, for an MPC with ``previous_input``.
    sim_method : str, default="RK45"
        ``solve_ivp`` method for the plant (``"Radau"`` for stiff plants).
    initial_box : ndarray of shape (n_states, 2), default=None
        Box the closed-loop experiment draws its initial states from
        (those from which the MPC is feasible are kept, see
        :func:`sktree_symbolic.mpc.feasible_initial_states`); ``None``
        means ``state_bounds``.
    settle_band : ndarray of shape (n_states,), default=None
        Half-width of the band around the set point used for the settling
        time; ``inf`` for states not tracked.

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr
    >>> case = isothermal_cstr()
    >>> case.x0, case.setpoint
    (array([0.75]), array([0.6]))
    """

    name: str
    system: NonlinearSystem
    controller: NonlinearMPC
    setpoint: np.ndarray
    state_bounds: np.ndarray
    x0: np.ndarray
    description: str = ""
    dt: float | None = None
    n_steps: int | None = None
    u_prev0: np.ndarray | None = None
    sim_method: str = "RK45"
    initial_box: np.ndarray | None = None
    settle_band: np.ndarray | None = None

    @property
    def law_bounds(self):
        """Box of the law's argument: the state bounds, then the input bounds with ``u_prev``."""
        if self.controller.previous_input:
            return np.vstack([self.state_bounds, self.system.input_bounds])
        return self.state_bounds.copy()


def isothermal_cstr(*, input_bounds=(0.0, 75.0), discretization="euler", ipopt_options=None):
    """The isothermal CSTR of the paper, with its MPC.

    Case study of Mitrai, "Discovering interpretable piecewise nonlinear
    model predictive control laws via symbolic decision trees": a
    continuous stirred-tank reactor with a third-order reaction,

    .. math:: \\frac{dx}{dt} = \\frac{F}{V}(x_f - x) - k x^3,

    with concentration ``x`` (state), feed flow ``F`` in L/min (input),
    ``V = 50`` L, ``x_f = 1`` and ``k = 2``; time is in minutes. The MPC has
    ``T = 10`` points, step ``h = 0.5`` min, explicit Euler, stage weight 1,
    terminal weight ``P = 100``, set point ``x_sp = 0.6``, moves bounded by
    ``h * Ubar = 0.5 * 50 = 25`` L/min and ``x`` in ``[0.1, 0.9]``. The
    closed loop starts from ``x0 = 0.75``.

    The paper does not state the bounds on ``F``. We take ``F`` in
    ``[0, 75]`` L/min: the paper reports MPC labels saturated at 75 L/min for
    ``x >= 0.69``, and a feed cannot be negative. At the set point the
    steady-state feed is ``F = 54`` L/min.

    Parameters
    ----------
    input_bounds : tuple of float, default=(0.0, 75.0)
        Bounds on ``F`` in L/min (see above).
    discretization : {"euler", "rk4"}, default="euler"
        Discretisation of the MPC model; the paper's is explicit Euler.
    ipopt_options : dict, default=None
        Extra IPOPT options for the MPC.

    Returns
    -------
    case : CaseStudy
        ``.system``, ``.controller``, ``.setpoint``, ``.state_bounds``
        (``[[0.1, 0.9]]``) and ``.x0`` (``[0.75]``).

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr
    >>> case = isothermal_cstr()
    >>> case.controller([0.8])
    array([75.])
    """
    V, xf, k = 50.0, 1.0, 2.0

    def reactor(x, u):
        return u[0] / V * (xf - x[0]) - k * x[0] ** 3

    system = NonlinearSystem(
        reactor,
        state_bounds=[(0.1, 0.9)],
        input_bounds=[tuple(input_bounds)],
        input_rate_bound=50.0,
        setpoint=0.6,
        state_names=["x"],
        input_names=["F"],
        name="isothermal_cstr",
    )
    controller = NonlinearMPC(
        system,
        horizon=10,
        step=0.5,
        stage_weight=1.0,
        terminal_weight=100.0,
        discretization=discretization,
        ipopt_options=ipopt_options,
    )
    return CaseStudy(
        name="isothermal_cstr",
        system=system,
        controller=controller,
        setpoint=controller.setpoint.copy(),
        state_bounds=system.state_bounds.copy(),
        x0=np.array([0.75]),
        dt=0.1,
        n_steps=50,
        settle_band=np.array([0.01]),
        description=(
            "Isothermal CSTR with a third-order reaction (Mitrai, 'Discovering "
            "interpretable piecewise nonlinear model predictive control laws via "
            "symbolic decision trees'); F in [0, 75] L/min assumed."
        ),
    )



def double_integrator(*, ipopt_options=None):
    """The double integrator of the MPT toolbox's explicit-MPC demo, with its MPC.

    The discrete-time system of the Multi-Parametric Toolbox (Herceg, Kvasnica,
    Jones and Morari, "Multi-Parametric Toolbox 3.0", ECC 2013; the
    ``mpt_demo_lti`` / explicit-MPC examples), with sampling period 1::

        x+ = A x + B u,  A = [[1, 1], [0, 1]],  B = [[1], [0.5]],
        |x_i| <= 5,  |u| <= 1,

    and the MPC ``min sum_{t=0..4} x_t' x_t + u_t^2 + x_5' P x_5`` over 5
    moves (``horizon=6`` points), ``P`` the DARE solution (the LQR's cost),
    hard state constraints on the predicted states ``x_1..x_5``. The MPC is
    a convex QP; its law is piecewise affine on polytopes. IPOPT solves it to
    1e-10, which is exact for the purpose of measuring a learned law.

    Parameters
    ----------
    ipopt_options : dict, default=None
        Extra IPOPT options for the MPC.

    Returns
    -------
    case : CaseStudy
        ``x0 = (-4, 2)``, 30 closed-loop steps; initial states drawn in the
        whole box (feasible ones kept).

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator
    >>> case = double_integrator()
    >>> case.system.evaluate([1.0, 2.0], [0.5]).tolist()    # A x + B u
    [3.5, 2.25]
    >>> case.controller([0.05, -0.02]).round(6)          # = -K x, no constraint active
    array([-0.007189])
    """
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[1.0], [0.5]])

    def step(x, u):
        return [A[0, 0] * x[0] + A[0, 1] * x[1] + B[0, 0] * u[0],
                A[1, 0] * x[0] + A[1, 1] * x[1] + B[1, 0] * u[0]]

    system = NonlinearSystem(
        step,
        state_bounds=[(-5.0, 5.0), (-5.0, 5.0)],
        input_bounds=[(-1.0, 1.0)],
        setpoint=[0.0, 0.0],
        state_names=["x1", "x2"],
        input_names=["u"],
        name="double_integrator",
        sampling_period=1.0,
    )
    controller = NonlinearMPC(
        system,
        horizon=6,
        stage_weight=1.0,
        input_weight=1.0,
        terminal_weight="dare",
        ipopt_options=ipopt_options,
    )
    return CaseStudy(
        name="double_integrator",
        system=system,
        controller=controller,
        setpoint=controller.setpoint.copy(),
        state_bounds=system.state_bounds.copy(),
        x0=np.array([-4.0, 2.0]),
        dt=1.0,
        n_steps=30,
        settle_band=np.array([0.01, 0.01]),
        description=(
            "Double integrator of the MPT toolbox's explicit-MPC demo (Herceg et al., ECC 2013): "
            "A = [[1, 1], [0, 1]], B = [[1], [0.5]], |x| <= 5, |u| <= 1, Q = I, R = 1, 5 moves, "
            "P from the DARE."
        ),
    )


#: Parameters of the exothermic CSTR (dimensionless; Mayne et al. 2011, Hertneck et al. 2018).
EXOTHERMIC_CSTR = dict(theta=20.0, k=300.0, M=5.0, x_f=0.3947, x_c=0.3816, alpha=0.117)


def exothermic_cstr(*, ipopt_options=None):
    """The dimensionless exothermic CSTR, open-loop unstable at its set point, with an MPC.

    From Mayne, Kerrigan, van Wyk and Falugi, "Tube-based robust nonlinear
    model predictive control", Int. J. Robust Nonlinear Control 21 (2011),
    and Hertneck, Koehler, Trimpe and Allgoewer, "Learning an approximate
    model predictive controller with guarantees", IEEE Control Systems
    Letters 2 (2018)::

        dx1/dt = (1/theta)(1 - x1) - k x1 exp(-M/x2)
        dx2/dt = (1/theta)(x_f - x2) + k x1 exp(-M/x2) - alpha u (x2 - x_c)

    with theta = 20, k = 300, M = 5, x_f = 0.3947, x_c = 0.3816,
    alpha = 0.117 (:data:`EXOTHERMIC_CSTR`); set point
    ``x_e = (0.2632, 0.6519)`` with ``u_e = 0.7583`` (an equilibrium to the
    four digits given; the often quoted 0.7853 is not one, its ``dx2/dt``
    is 8.5e-4, a hundred times larger); ``|x - x_e| <= 0.2`` componentwise,
    ``u`` in ``[0, 2]``. The MPC: ``Q = I``, ``R = 1e-4`` on
    ``u - u_e``, sampling period 2, 10 moves (``horizon=11``), RK4 with 4
    substeps per move, terminal weight the DARE solution of the
    linearisation (our choice: the sources use a terminal region).

    Parameters
    ----------
    ipopt_options : dict, default=None
        Extra IPOPT options for the MPC.

    Returns
    -------
    case : CaseStudy
        ``x0 = x_e + (-0.15, 0.15)``, 50 closed-loop steps (t = 100),
        settling band 0.01.

    Examples
    --------
    >>> from sktree_symbolic.mpc import exothermic_cstr
    >>> case = exothermic_cstr()
    >>> bool(abs(case.system.evaluate([0.2632, 0.6519], [0.7583])).max() < 1e-5)
    True
    """
    p = EXOTHERMIC_CSTR
    xe = np.array([0.2632, 0.6519])
    ue = 0.7583

    def reactor(x, u):
        r = p["k"] * x[0] * ca.exp(-p["M"] / x[1])
        return [(1.0 - x[0]) / p["theta"] - r,
                (p["x_f"] - x[1]) / p["theta"] + r - p["alpha"] * u[0] * (x[1] - p["x_c"])]

    system = NonlinearSystem(
        reactor,
        state_bounds=np.column_stack([xe - 0.2, xe + 0.2]),
        input_bounds=[(0.0, 2.0)],
        setpoint=xe,
        state_names=["x1", "x2"],
        input_names=["u"],
        name="exothermic_cstr",
    )
    controller = NonlinearMPC(
        system,
        horizon=11,
        step=2.0,
        stage_weight=1.0,
        input_weight=1e-4,
        input_setpoint=ue,
        terminal_weight="dare",
        discretization="rk4",
        substeps=4,
        ipopt_options=ipopt_options,
    )
    return CaseStudy(
        name="exothermic_cstr",
        system=system,
        controller=controller,
        setpoint=xe.copy(),
        state_bounds=system.state_bounds.copy(),
        x0=xe + np.array([-0.15, 0.15]),
        dt=2.0,
        n_steps=50,
        settle_band=np.array([0.01, 0.01]),
        description=(
            "Exothermic CSTR (Mayne et al. 2011; Hertneck et al. 2018), dimensionless; "
            "x_e = (0.2632, 0.6519), u_e = 0.7583, |x - x_e| <= 0.2, u in [0, 2], Q = I, R = 1e-4, "
            "sampling period 2, 10 moves, DARE terminal weight (ours)."
        ),
    )


#: Parameters of the Van de Vusse CSTR of do-mpc's examples (Klatt and Engell).
VAN_DE_VUSSE = dict(
    k0_ab=1.287e12, k0_bc=1.287e12, k0_ad=9.043e9, E_ab=9758.3, E_bc=9758.3, E_ad=8560.0,
    dH_ab=4.2, dH_bc=-11.0, dH_ad=-41.85, rho=0.9342, Cp=3.01, Cp_k=2.0, A_R=0.215,
    V_R=10.01, m_k=5.0, T_in=130.0, K_w=4032.0, C_A0=5.1,
)


def van_de_vusse_cstr(*, substeps=4, soft_penalty=1e3, ipopt_options=None):
    """The Van de Vusse CSTR of do-mpc's examples, with its MPC on the previous input.

    Klatt and Engell, "Gain-scheduling trajectory control of a continuous
    stirred tank reactor", Computers & Chemical Engineering 22 (1998), as
    implemented in do-mpc's ``examples/CSTR`` (Fiedler et al., "do-mpc:
    Towards FAIR nonlinear and robust model predictive control", Control
    Engineering Practice 140, 2023), whose approximate-MPC example learns
    the same law with a neural network. States ``C_a``, ``C_b`` (mol/L),
    ``T_R``, ``T_K`` (degC); inputs ``F`` (1/h) and ``Q_dot`` (kJ/h)::

        k_i = k0_i exp(-E_i / (T_R + 273.15))
        dC_a = F (C_A0 - C_a) - k1 C_a - k3 C_a^2
        dC_b = -F C_b + k1 C_a - k2 C_b
        dT_R = (k1 C_a dH_ab + k2 C_b dH_bc + k3 C_a^2 dH_ad) / (-rho Cp)
               + F (T_in - T_R) + K_w A_R (T_K - T_R) / (rho Cp V_R)
        dT_K = (Q_dot + K_w A_R (T_R - T_K)) / (m_k Cp_k)

    with the constants of :data:`VAN_DE_VUSSE`. Bounds ``C_a, C_b`` in
    ``[0.1, 2]``, ``T_R, T_K`` in ``[50, 140]``, ``F`` in ``[5, 100]``,
    ``Q_dot`` in ``[-8500, 0]``. The MPC: sampling period 0.005 h, 20
    moves (``horizon=21``), stage and terminal cost
    ``(C_b - 0.6)^2 + (C_a - 0.7)^2``, move weights 0.1 on ``F`` and 1e-3
    on ``Q_dot`` on the scaled inputs (``F / 100``, ``Q_dot / 2000``, as
    do-mpc's ``rterm`` on its scaled variables), temperatures scaled by
    100, ``previous_input=True``: the law maps ``(C_a, C_b, T_R, T_K, F_prev,
    Q_dot_prev)`` to ``(F, Q_dot)``. The model is stiff (eigenvalues near
    ``x0`` down to about -120 1/h): RK4 with ``substeps`` steps per move
    (``h lambda`` about -0.15 with 4 substeps, well inside RK4's stability
    region) and the plant integrated with ``Radau``. The state bounds are
    soft (weight ``soft_penalty`` per unit of slack) so that every sampled
    state gets a label; do-mpc makes only ``T_R <= 140`` soft (its
    collocation scheme is also not ours).

    Parameters
    ----------
    substeps : int, default=4
        RK4 steps per move of the MPC's model (4: one move agrees with
        ``solve_ivp(method="Radau")`` to 1e-6 relative over the initial box
        at moderate inputs; at the extreme inputs ``F = 100``,
        ``Q_dot = -8500`` to about 2e-5).
    soft_penalty : float or None, default=1e3
        L1 weight of the state-bound slacks; ``None`` for hard bounds.
    ipopt_options : dict, default=None
        Extra IPOPT options for the MPC.

    Returns
    -------
    case : CaseStudy
        ``x0 = (0.8, 0.5, 134.14, 130)``, ``u_prev0 = (5, 0)``, 60
        closed-loop steps (0.3 h), settling band 0.01 mol/L on ``C_a`` and
        ``C_b``.

    Examples
    --------
    >>> from sktree_symbolic.mpc import van_de_vusse_cstr
    >>> case = van_de_vusse_cstr()
    >>> case.controller.n_law_inputs
    6
    """
    p = VAN_DE_VUSSE

    def reactor(x, u):
        Ca, Cb, TR, TK = x[0], x[1], x[2], x[3]
        F, Qd = u[0], u[1]
        k1 = p["k0_ab"] * ca.exp(-p["E_ab"] / (TR + 273.15))
        k2 = p["k0_bc"] * ca.exp(-p["E_bc"] / (TR + 273.15))
        k3 = p["k0_ad"] * ca.exp(-p["E_ad"] / (TR + 273.15))
        heat = (k1 * Ca * p["dH_ab"] + k2 * Cb * p["dH_bc"] + k3 * Ca ** 2 * p["dH_ad"])
        return [
            F * (p["C_A0"] - Ca) - k1 * Ca - k3 * Ca ** 2,
            -F * Cb + k1 * Ca - k2 * Cb,
            heat / (-p["rho"] * p["Cp"]) + F * (p["T_in"] - TR)
            + p["K_w"] * p["A_R"] * (TK - TR) / (p["rho"] * p["Cp"] * p["V_R"]),
            (Qd + p["K_w"] * p["A_R"] * (TR - TK)) / (p["m_k"] * p["Cp_k"]),
        ]

    x0 = np.array([0.8, 0.5, 134.14, 130.0])
    system = NonlinearSystem(
        reactor,
        state_bounds=[(0.1, 2.0), (0.1, 2.0), (50.0, 140.0), (50.0, 140.0)],
        input_bounds=[(5.0, 100.0), (-8500.0, 0.0)],
        setpoint=[0.7, 0.6, x0[2], x0[3]],
        state_names=["C_a", "C_b", "T_R", "T_K"],
        input_names=["F", "Q_dot"],
        name="van_de_vusse_cstr",
    )
    controller = NonlinearMPC(
        system,
        horizon=21,
        step=0.005,
        stage_weight=np.diag([1.0, 1.0, 0.0, 0.0]),
        terminal_weight=0.0,
        move_weight=np.diag([0.1 / 100.0 ** 2, 1e-3 / 2000.0 ** 2]),
        previous_input=True,
        soft_penalty=soft_penalty,
        discretization="rk4",
        substeps=substeps,
        state_scale=[1.0, 1.0, 100.0, 100.0],
        input_scale=[100.0, 2000.0],
        ipopt_options=ipopt_options,
    )
    return CaseStudy(
        name="van_de_vusse_cstr",
        system=system,
        controller=controller,
        setpoint=controller.setpoint.copy(),
        state_bounds=system.state_bounds.copy(),
        x0=x0,
        dt=0.005,
        n_steps=60,
        u_prev0=np.array([5.0, 0.0]),
        sim_method="Radau",
        initial_box=np.array([[0.5, 1.1], [0.4, 0.8], [125.0, 138.0], [120.0, 135.0]]),
        settle_band=np.array([0.01, 0.01, np.inf, np.inf]),
        description=(
            "Van de Vusse CSTR of do-mpc's examples (Klatt and Engell 1998): 4 states, 2 inputs, "
            "sampling period 0.005 h, 20 moves, cost (C_b - 0.6)^2 + (C_a - 0.7)^2, move weights "
            "0.1 (F/100) and 1e-3 (Q_dot/2000), law of (x, u_prev); soft state bounds."
        ),
    )


#: Parameters of the quadcopter of soeampc's ``examples/quadcopter/dynamics/f.py``.
QUADCOPTER = dict(d0=10.0, d1=8.0, n0=10.0, k_T=0.91, g=9.8)


def quadcopter(*, soft_penalty=1e4, substeps=2, ipopt_options=None):
    """The 10-state quadcopter of Hose, Koehler, Zeilinger and Trimpe's soeampc, with an MPC.

    The example ``examples/quadcopter`` of the repository ``hshose/soeampc``
    ("Approximate nonlinear model predictive control with safety-augmented
    neural networks"): position ``p = (x0, x1, x2)``, velocity
    ``v = (x3, x4, x5)``, and two angle/rate pairs ``(x6, x7)``, ``(x8, x9)``;
    inputs two angle commands ``u0``, ``u1`` and the thrust ``u2`` (its
    deviation from hover)::

        dp  = v
        dv  = (g tan(x6), g tan(x8), k_T u2)
        dx6 = -d1 x6 + x7,   dx7 = -d0 x6 + n0 u0
        dx8 = -d1 x8 + x9,   dx9 = -d0 x8 + n0 u1

    with ``d0 = 10``, ``d1 = 8``, ``n0 = 10``, ``k_T = 0.91``, ``g = 9.8``
    (:data:`QUADCOPTER`). Box (degrees for the angles ``x6``, ``x8``)::

        x_min = (-2.5, -2.5, -3, -3, -3, -5, -20 deg, -3 pi, -20 deg, -3 pi)
        x_max = (0.145, 2.5, 2.5, 3, 3, 5, 20 deg, 3 pi, 20 deg, 3 pi)

    ``|u0|, |u1| <= 35 deg``, ``u2`` in ``[-9.81/0.91, 18 - 9.81/0.91]``
    (total thrust in ``[0, 18]``). The MPC: sampling period 0.1 s, ``N = 10``
    moves (``horizon=11``), ``Q = diag(1, 1, 1, 0.01, ..., 0.01)``,
    ``R = 0.5 I``, set point the origin with hover input ``u = 0``, terminal
    weight ``P`` from the DARE of the discretised linearisation at the
    origin, all ten state bounds soft. The plant decouples into three
    channels: ``u0`` drives ``(x0, x3, x6, x7)``, ``u1`` drives
    ``(x1, x4, x8, x9)``, ``u2`` drives ``(x2, x5)``.

    Where soeampc's setup leaves a choice open, or this package's MPC cannot
    follow it, the choice made here (see the user guide's case-study page):

    - the model is integrated by RK4 with ``substeps`` steps per move
      (soeampc: acados' implicit Runge-Kutta, its settings not published);
      the plant in closed loop by ``solve_ivp``;
    - the inputs are the decision variables (soeampc optimises ``v`` in
      ``u = K_delta x + v`` with a pre-stabilising gain from its offline
      design, and weighs ``v`` by ``R``); here ``R`` weighs ``u``;
    - the soft state bounds have an exact L1 penalty ``soft_penalty`` per
      unit of slack and predicted point (soeampc: ``1e6 s^2 + 1e4 s``; this
      MPC has no quadratic slack term);
    - no terminal set constraint (soeampc's ``x' P x <= alpha^2`` belongs
      to its robust design) and no constraint tightening;
    - IPOPT (this package's solver) instead of acados' SQP.

    Parameters
    ----------
    soft_penalty : float, default=1e4
        L1 weight of the state-bound slacks.
    substeps : int, default=2
        RK4 steps per 0.1 s move of the MPC's model.
    ipopt_options : dict, default=None
        Extra IPOPT options for the MPC.

    Returns
    -------
    case : CaseStudy
        ``x0 = (-1, 1, 1, 0, ..., 0)``, 100 closed-loop steps (10 s),
        initial states drawn in the box, settling band 0.05 on positions and
        velocities, 1 degree on the angles, 0.1 rad/s on the rates.

    Examples
    --------
    >>> from sktree_symbolic.mpc import quadcopter
    >>> case = quadcopter()
    >>> case.system.n_states, case.system.n_inputs, case.controller.horizon
    (10, 3, 11)
    >>> case.system.evaluate([0, 0, 0, 1, 0, 0, 0.1, 0, 0, 0], [0, 0, 1]).round(4).tolist()
    [1.0, 0.0, 0.0, 0.9833, 0.0, 0.91, -0.8, -1.0, 0.0, 0.0]
    """
    p = QUADCOPTER
    deg = np.pi / 180.0

    def dynamics(x, u):
        return [x[3], x[4], x[5],
                p["g"] * ca.tan(x[6]), p["g"] * ca.tan(x[8]), p["k_T"] * u[2],
                -p["d1"] * x[6] + x[7], -p["d0"] * x[6] + p["n0"] * u[0],
                -p["d1"] * x[8] + x[9], -p["d0"] * x[8] + p["n0"] * u[1]]

    x_min = [-2.5, -2.5, -3.0, -3.0, -3.0, -5.0, -20 * deg, -3 * np.pi, -20 * deg, -3 * np.pi]
    x_max = [0.145, 2.5, 2.5, 3.0, 3.0, 5.0, 20 * deg, 3 * np.pi, 20 * deg, 3 * np.pi]
    hover = 9.81 / 0.91
    system = NonlinearSystem(
        dynamics,
        state_bounds=list(zip(x_min, x_max, strict=True)),
        input_bounds=[(-35 * deg, 35 * deg), (-35 * deg, 35 * deg), (-hover, 18.0 - hover)],
        setpoint=np.zeros(10),
        state_names=["p_x", "p_y", "p_z", "v_x", "v_y", "v_z", "phi", "phi_rate", "theta", "theta_rate"],
        input_names=["phi_cmd", "theta_cmd", "thrust"],
        name="quadcopter",
    )
    controller = NonlinearMPC(
        system,
        horizon=11,
        step=0.1,
        stage_weight=np.diag([1.0, 1.0, 1.0] + [0.01] * 7),
        input_weight=0.5,
        terminal_weight="dare",
        soft_penalty=soft_penalty,
        discretization="rk4",
        substeps=substeps,
        ipopt_options=ipopt_options,
    )
    box = system.state_bounds.copy()
    return CaseStudy(
        name="quadcopter",
        system=system,
        controller=controller,
        setpoint=controller.setpoint.copy(),
        state_bounds=box,
        x0=np.array([-1.0, 1.0, 1.0, 0, 0, 0, 0, 0, 0, 0]),
        dt=0.1,
        n_steps=100,
        initial_box=box.copy(),
        settle_band=np.array([0.05] * 6 + [1 * deg, 0.1, 1 * deg, 0.1]),
        description=(
            "Quadcopter of soeampc (Hose et al.): 10 states, 3 inputs, sampling period 0.1 s, 10 moves, "
            "Q = diag(1, 1, 1, 0.01 x 7), R = 0.5 I, DARE terminal weight, soft state bounds (L1, 1e4), "
            "RK4 model."
        ),
    )
