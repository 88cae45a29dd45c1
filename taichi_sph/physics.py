"""Per-pair physics of the paper, section 2: one small function per term.

Every ``ti.func`` has a numpy twin (``*_np``) used by the tests and by the scene set-up.
Symbols follow the paper: ``x_ij = x_i - x_j``, ``r2 = |x_ij|^2``, ``w`` = W_ij, ``dw`` =
grad_i W_ij. The sound speed in eq. (5) is the constant c0 (density varies by about 1 %,
so the local Tait sound speed would differ from c0 by about 3 %).
"""

import math

import numpy as np
import taichi as ti

KERNEL_RADIUS = 3.0  # R at which the Gaussian of eq. (1) is truncated


# ----------------------------------------------------------------------------- kernel, eq. (1)
def kernel_norm(h: float) -> float:
    """pi^(-d/2) h^(-d) of eq. (1) for d = 2."""
    return 1.0 / (math.pi * h * h)


@ti.func
def kernel_w(r2, inv_h2, norm):
    """W(r) = norm exp(-r^2/h^2), eq. (1); the caller keeps r <= R h."""
    return norm * ti.exp(-r2 * inv_h2)


@ti.func
def kernel_grad_factor(w, inv_h2):
    """grad_i W_ij = factor * x_ij with factor = dW/dr / r = -2 W / h^2."""
    return -2.0 * w * inv_h2


# The hot loops read W from a table of exp(-q^2) at KERNEL_TABLE_SIZE even steps of q^2 in
# [0, R^2], linearly interpolated: one multiply-add instead of an exp per pair. The
# interpolation error is below 1e-6 of W(0) (tests/test_kernel.py); the step is 1.7x faster.
KERNEL_TABLE_SIZE = 4096


def kernel_table_np(n: int = KERNEL_TABLE_SIZE) -> np.ndarray:
    """exp(-q^2) at q^2 = k R^2 / n, k = 0..n+1 (one spare entry past the support)."""
    return np.exp(-np.arange(n + 2) * (KERNEL_RADIUS ** 2 / n))


def kernel_table_scale(h: float, n: int = KERNEL_TABLE_SIZE) -> float:
    """Factor turning r^2 into the table's fractional index."""
    return n / (KERNEL_RADIUS ** 2 * h * h)


@ti.func
def kernel_w_tab(r2, scale, table: ti.template(), norm):
    """W(r) of eq. (1) from the table; the caller keeps r < R h."""
    s = r2 * scale
    k = ti.cast(s, ti.i32)
    t = s - k
    return norm * (table[k] + t * (table[k + 1] - table[k]))


def kernel_w_tab_np(r, h, n: int = KERNEL_TABLE_SIZE):
    table = kernel_table_np(n)
    s = np.asarray(r, float) ** 2 * kernel_table_scale(h, n)
    k = np.minimum(s.astype(int), n)
    t = s - k
    w = (table[k] + t * (table[k + 1] - table[k])) / (math.pi * h * h)
    return np.where(np.asarray(r) < KERNEL_RADIUS * h, w, 0.0)


def kernel_w_np(r, h):
    r = np.asarray(r, dtype=float)
    w = np.exp(-(r / h) ** 2) / (math.pi * h * h)
    return np.where(r <= KERNEL_RADIUS * h, w, 0.0)


def kernel_grad_np(x_ij, h):
    """grad_i W_ij for an array of separation vectors (..., 2)."""
    x_ij = np.asarray(x_ij, dtype=float)
    r = np.linalg.norm(x_ij, axis=-1)
    return (-2.0 * kernel_w_np(r, h) / (h * h))[..., None] * x_ij


# ----------------------------------------------------------------------------- Tait EOS, eq. (4)
@ti.func
def tait_pressure(rho, rho0, b, gamma, gamma_int):
    """p = B ((rho/rho0)^gamma - 1), B = rho0 c0^2 / gamma. ``gamma_int`` is gamma when gamma
    is a whole number, else 0: a whole power is done by multiplication, 4x faster than pow."""
    ratio = rho / rho0
    power = 0.0
    if gamma_int > 0:
        power = ti.pow(ratio, gamma_int)
    else:
        power = ti.pow(ratio, gamma)
    return b * (power - 1.0)


def whole_exponent(gamma: float) -> int:
    """The ``gamma_int`` argument of :func:`tait_pressure` for an exponent gamma."""
    return int(gamma) if float(gamma).is_integer() and 0 < gamma < 64 else 0


@ti.func
def tait_density(p, rho0, b, gamma):
    """Inverse of eq. (4): rho = rho0 (1 + p / B)^(1/gamma); p below -B is clipped."""
    return rho0 * ti.pow(ti.max(1.0 + p / b, 1e-6), 1.0 / gamma)


def tait_b(rho0: float, c0: float, gamma: float) -> float:
    return rho0 * c0 * c0 / gamma


def tait_pressure_np(rho, rho0, c0, gamma):
    return tait_b(rho0, c0, gamma) * ((np.asarray(rho) / rho0) ** gamma - 1.0)


def tait_density_np(p, rho0, c0, gamma):
    b = tait_b(rho0, c0, gamma)
    return rho0 * np.maximum(1.0 + np.asarray(p) / b, 1e-6) ** (1.0 / gamma)


# ----------------------------------------------------------------------------- viscosity, eq. (5)
@ti.func
def artificial_viscosity(v_ij, x_ij, r2, rho_mean, alpha, c0, h, eps_h2):
    """Monaghan's Pi_ij = max(-alpha c h (v_ij . x_ij) / (rho_ij (r^2 + eps h^2)), 0).

    Without a branch: in a moving flow the sign of v_ij . x_ij is a coin toss for the branch
    predictor, and the rates kernel is 18 % faster computing both sides (tools/benchmark.py)."""
    vr = v_ij.dot(x_ij)
    return ti.max(-alpha * c0 * h * vr / (rho_mean * (r2 + eps_h2)), 0.0)


def artificial_viscosity_np(v_ij, x_ij, rho_mean, alpha, c0, h, eps):
    v_ij, x_ij = np.asarray(v_ij, float), np.asarray(x_ij, float)
    vr = np.sum(v_ij * x_ij, axis=-1)
    r2 = np.sum(x_ij * x_ij, axis=-1)
    return np.maximum(-alpha * c0 * h * vr / (rho_mean * (r2 + eps * h * h)), 0.0)
