"""Controllers that leave Python: a self-describing JSON document and a dependency-free C99 header
and source of every controller gaitsynth synthesises, for a robot's control loop.

Three families are exported:

* ``step-push`` -- a :class:`~gaitsynth.synthesis.controllers.Controller` of the midstance
  velocity v0: the absolute-value step size (eq. 6.10, the thesis controller 6.14 with equal
  slopes) and the piecewise push-off (eq. 6.12); the thesis controller, the Pareto points and the
  most robust controller are of this family;
* ``speed-family`` -- a :class:`~gaitsynth.synthesis.speed_control.SpeedFamily` of (v0, v_t): the
  same curves with parameters polynomial in the commanded speed v_t (Sec. 6.5);
* ``explicit-3d`` -- an :class:`~gaitsynth.synthesis.explicit.ExplicitController` of the 3D IP's
  (γ, v): bilinear interpolation in a table of planned first steps, clipped to the control box.

Every export carries its *design domain* (a box of inputs) and one *fallback* per input.  The
contract, the same in Python (:meth:`ControllerExport.evaluate`) and in C: an input that is not
finite is replaced by its fallback (status bit :data:`STATUS_NOT_FINITE`; the speed family's v0
by the commanded speed, so that the command's own nominal gait is taken), an input outside the
domain is clamped to it (bit :data:`STATUS_CLAMPED`), and the controller is evaluated there.
Inside the domain the output is the Python controller's own, and the C code repeats its
arithmetic operation by operation (compile without ``-ffast-math``; ``-std=c99`` turns off the
contraction of products and sums into fused multiply-adds), so the two agree to rounding.
The C code allocates nothing and calls nothing from libm but ``fabs``, ``fmin`` and ``fmax``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CompilerNotFound, CorruptFile, GaitsynthError, ParameterError
from ..io import atomic_write_text
from ..results import decode, encode
from .controllers import AbsValueStepSize, Controller, PiecewisePushoff

__all__ = ["FORMAT", "FAMILIES", "STATUS_OK", "STATUS_CLAMPED", "STATUS_NOT_FINITE", "UNITS", "ControllerExport",
           "describe", "document", "from_document", "read", "c_sources", "export", "c_double", "check_c", "check_inputs",
           "SPECIAL_INPUTS"]

FORMAT = "gaitsynth-controller/1"
"""The ``format`` member of an exported JSON document (how :func:`gaitsynth.load` recognises it)."""

FAMILIES = ("step-push", "speed-family", "explicit-3d")

STATUS_OK = 0
STATUS_CLAMPED = 1
"""Status bit: an input was outside the design domain and was clamped to its nearest edge."""
STATUS_NOT_FINITE = 2
"""Status bit: an input was NaN or infinite and was replaced by its fallback."""

UNITS: dict[str, str] = {
    "v0": "midstance angular velocity of the stance leg, in units of sqrt(g/l) (non-dimensional, thesis Sec. 3.1)",
    "v_t": "commanded midstance velocity, in units of sqrt(g/l) (Sec. 6.5)",
    "gamma": "midstance lean of the 3D IP, rad (Ch. 5)",
    "v": "midstance speed of the 3D IP, in units of sqrt(g l) (Ch. 5)",
    "x": "step size x_st = 2 sin(phi) (eq. 3.3), in leg lengths l",
    "z": "step width of the 3D IP, in leg lengths l",
    "p": "push-off impulse along the stance leg just before heel strike, in units of m sqrt(g l) (eq. 3.8)",
}
"""What each input and output means and its unit: the models are non-dimensional with mass m,
leg length l and time sqrt(l/g) (thesis Sec. 3.1); for Ranger l = 0.96 m (App. D)."""


def _finite_box(box: Any) -> list[tuple[float, float]]:
    return [(float(lo), float(hi)) for lo, hi in zip(box.lo, box.hi)]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ControllerExport:
    """A controller with what an export of it states: its family, inputs and outputs, the design
    domain (``domain[k]`` the range of input k), a fallback per input (used where that input is
    not finite), the model it was designed for, and a base name for the C files.

    :meth:`evaluate` is the exported contract in Python (the C code computes the same)."""

    family: str
    controller: Any
    domain: tuple[tuple[float, float], ...]
    fallback: tuple[float, ...]
    model: Any = None
    name: str = "gs_controller"

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise ParameterError(f"family must be one of {', '.join(FAMILIES)}; got {self.family!r}",
                                 parameter='family', allowed=f"one of {', '.join(FAMILIES)}")
        dom = tuple((float(lo), float(hi)) for lo, hi in self.domain)
        if len(dom) != len(self.inputs) or len(self.fallback) != len(self.inputs):
            raise ParameterError(f"the {self.family} controller takes {len(self.inputs)} input(s) "
                                 f"({', '.join(self.inputs)}): give one domain range and one fallback each",
                                 parameter='domain')
        for name, (lo, hi), fb in zip(self.inputs, dom, self.fallback):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ParameterError(f"domain of {name} must be finite (lo, hi) with lo <= hi, got {(lo, hi)!r}",
                                     parameter='domain', allowed='finite (lo, hi) with lo <= hi')
            if not lo <= float(fb) <= hi:
                raise ParameterError(f"fallback of {name} must lie in its domain [{lo!r}, {hi!r}], got {fb!r}",
                                     parameter='fallback', allowed=f'lie in its domain [{lo!r}, {hi!r}]')
        object.__setattr__(self, "domain", dom)
        object.__setattr__(self, "fallback", tuple(float(f) for f in self.fallback))
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", self.name):
            raise ParameterError(f"name must be a C identifier (letters, digits, _; not starting with a digit), "
                                 f"got {self.name!r}",
                                 parameter='name', allowed='a C identifier (letters, digits, _; not starting with a digit)')

    @property
    def inputs(self) -> tuple[str, ...]:
        return {"step-push": ("v0",), "speed-family": ("v0", "v_t"), "explicit-3d": ("gamma", "v")}[self.family]

    @property
    def outputs(self) -> tuple[str, ...]:
        return ("x", "z", "p") if self.family == "explicit-3d" else ("x", "p")

    def guard(self, *inputs: Any) -> tuple[list[np.ndarray], np.ndarray]:
        """The inputs as evaluated (non-finite ones replaced by their fallback, then clamped to the
        domain) and the status bits per element."""
        if len(inputs) != len(self.inputs):
            raise ParameterError(f"the {self.family} controller takes {len(self.inputs)} input(s) "
                                 f"({', '.join(self.inputs)}), got {len(inputs)}",
                                 parameter='domain')
        arrays = np.broadcast_arrays(*(np.asarray(a, float) for a in inputs))
        status = np.zeros(arrays[0].shape, np.int64)
        order = [1, 0] if self.family == "speed-family" else list(range(len(arrays)))   # v_t before v0
        out: list[np.ndarray] = [np.empty(0)] * len(arrays)
        for k in order:
            a = arrays[k]
            bad = ~np.isfinite(a)
            fb = out[1] if (self.family == "speed-family" and k == 0) else self.fallback[k]
            a = np.where(bad, fb, a)
            lo, hi = self.domain[k]
            outside = (a < lo) | (a > hi)
            out[k] = np.clip(a, lo, hi)
            status |= np.where(bad, STATUS_NOT_FINITE, 0) | np.where(outside, STATUS_CLAMPED, 0)
        return out, status

    def evaluate(self, *inputs: Any) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
        """The outputs (a tuple of arrays, :attr:`outputs`) and the status bits at ``inputs``
        (arrays broadcast), as the exported C code computes them."""
        args, status = self.guard(*inputs)
        c = self.controller
        if self.family == "step-push":
            x, p = c(args[0])
            return (np.asarray(x, float), np.asarray(p, float)), status
        if self.family == "speed-family":
            x, p = c.control(args[0], args[1])
            return (np.asarray(x, float), np.asarray(p, float)), status
        u = c.evaluate(args[0], args[1])
        return (u[..., 0], u[..., 1], u[..., 2]), status


def _unwrap(controller: Any) -> Any:
    """A Pareto point's or a most-robust search's controller; anything else as it is."""
    from .most_robust import MostRobust
    from .pareto import ParetoPoint
    return controller.controller if isinstance(controller, (MostRobust, ParetoPoint)) else controller


def describe(controller: Any, *, model: Any = None, domain: Any = None, name: str | None = None) -> ControllerExport:
    """The export of ``controller``: its family, design domain, fallbacks and model.

    Parameters
    ----------
    controller : Controller, ParetoPoint, MostRobust, SpeedFamily or ExplicitController
        The controller (a Pareto point's or a most-robust search's is taken from it).  A
        :class:`Controller` must be the thesis family (eqs 6.10, 6.12).
    model : DesignContext or model, optional
        What it was designed for: a :class:`~gaitsynth.DesignContext` gives the model and the
        default domain C_∞ (Sec. 6.2); a model only the model.  Required for a
        :class:`Controller` (or give ``domain``) and for the explicit controller (the 3D IP);
        a speed family knows its own.
    domain : sequence of (lo, hi), optional
        The design domain, one range per input (default: C_∞ of the design context for v0;
        the model's V_0 box for v0 and the design targets for v_t; the table's grid for (γ, v)).
    name : str, optional
        Base name of the C files and header guard (a C identifier; default ``gs_<family>``).

    Returns
    -------
    ControllerExport

    Raises
    ------
    ParameterError
        For a controller of another family, a missing model or domain, or a domain that is not
        a finite box containing the fallbacks.
    """
    from ..models import IP2D
    from .design import DesignContext
    from .explicit import ExplicitController
    from .speed_control import SpeedFamily
    c = _unwrap(controller)
    ctx = model if isinstance(model, DesignContext) else None
    mdl = ctx.model if ctx is not None else model
    dom: Any = None
    if domain is not None:
        dom = tuple(tuple(d) for d in np.atleast_2d(np.asarray(domain, float)).tolist())
    if isinstance(c, Controller):
        if not (isinstance(c.step, AbsValueStepSize) and isinstance(c.push, PiecewisePushoff)):
            raise ParameterError("export takes the thesis family of controllers (absolute-value step size 6.10 with "
                                 f"the piecewise push-off 6.12), got {c.step.kind}+{c.push.kind}",
                                 parameter='controller')
        if dom is None:
            if ctx is None:
                raise ParameterError("give model=DesignContext (its C_∞ is the design domain) or domain=[(lo, hi)] "
                                     "for a controller of v0",
                                     parameter='model')
            dom = (tuple(ctx.c_inf.bounds),)
        if mdl is not None and not isinstance(mdl, IP2D):
            raise ParameterError(f"a controller of v0 is designed for a 2D IP, got {type(mdl).__name__}", parameter='model')
        return ControllerExport(family="step-push", controller=c, domain=dom, fallback=(c.step.v_star,), model=mdl,
                                name=name or "gs_step_push")
    if isinstance(c, SpeedFamily):
        t = np.asarray(c.targets, float)
        dom = dom or (_finite_box(c.model.state_box)[0], (float(t[0]), float(t[-1])))
        mid = float(t[len(t) // 2])         # v0's fallback is v_t (the guard's rule); listed as the same number
        return ControllerExport(family="speed-family", controller=c, domain=dom, fallback=(mid, mid),
                                model=c.model, name=name or "gs_speed_family")
    if isinstance(c, ExplicitController):
        from ..models.ip3d import IP3D
        if not isinstance(mdl, IP3D):
            raise ParameterError("the explicit controller is designed for the 3D IP: give model=gs.IP3D(...) "
                                 "(the model with the limits it was synthesised for)",
                                 parameter='model')
        grid = ((float(c.gammas[0]), float(c.gammas[-1])), (float(c.speeds[0]), float(c.speeds[-1])))
        dom = dom or grid
        fallback = (min(max(0.0, dom[0][0]), dom[0][1]), min(max(c.goal.speed, dom[1][0]), dom[1][1]))
        return ControllerExport(family="explicit-3d", controller=c, domain=dom, fallback=fallback, model=mdl,
                                name=name or "gs_explicit_3d")
    raise ParameterError("export takes a Controller, ParetoPoint, MostRobust, SpeedFamily or ExplicitController, "
                         f"got {type(controller).__name__}",
                         parameter='controller')


# -- JSON -----------------------------------------------------------------------------------------
def _to_json_tree(tree: Any) -> Any:
    """An :func:`~gaitsynth.results.encode` tree as strict JSON: arrays inline with their dtype
    and shape, non-finite floats tagged (as :mod:`gaitsynth.results` tags them)."""
    if isinstance(tree, np.ndarray):
        return {"__ndarray__": _to_json_tree(tree.ravel().tolist()), "dtype": tree.dtype.str, "shape": list(tree.shape)}
    if isinstance(tree, float) and not math.isfinite(tree):
        return {"__float__": repr(tree)}
    if isinstance(tree, dict):
        return {k: _to_json_tree(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_to_json_tree(v) for v in tree]
    return tree


def _from_json_tree(tree: Any) -> Any:
    if isinstance(tree, dict):
        if "__ndarray__" in tree:
            flat = [float(v["__float__"]) if isinstance(v, dict) else v for v in tree["__ndarray__"]]
            return np.asarray(flat, dtype=np.dtype(tree["dtype"])).reshape(tree["shape"])
        return {k: _from_json_tree(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_from_json_tree(v) for v in tree]
    return tree


def _parameters(e: ControllerExport) -> dict[str, Any]:
    """The controller's parameters in readable form (the C constants)."""
    c = e.controller
    if e.family == "step-push":
        s, p = c.step, c.push
        return {"form": "x = x_star + (v0 < v_star ? alpha_left (v_star - v0) : alpha_right (v0 - v_star)) (eq. 6.10); "
                        "p = max(min(p_star - alpha_p (v0 - v_star), p0 - beta_p v0), 0) (eq. 6.12)",
                "v_star": s.v_star, "x_star": s.x_star, "alpha_left": s.alpha_left, "alpha_right": s.alpha_right,
                "p_star": p.p_star, "alpha_p": p.alpha_p, "p0": p.p0, "beta_p": p.beta_p}
    if e.family == "speed-family":
        from .speed_control import PARAMS
        return {"form": "theta_j(v_t) = sum_i coef[j][i] v_t^i; x = x_star + alpha |v0 - v_t|; "
                        "p = max(min(p_star - alpha_p (v0 - v_t), p0 - beta_p v0), 0) (eqs 6.10, 6.12, Sec. 6.5)",
                "degree": c.degree, "coef": {n: c.coef[j].tolist() for j, n in enumerate(PARAMS)},
                "targets": np.asarray(c.targets).tolist()}
    return {"form": "bilinear interpolation in table[i][j] = (x, z, p) at (gammas[i], speeds[j]), clipped to "
                    "[lower, upper] (thesis Sec. 6.5)",
            "goal": dataclasses.asdict(c.goal), "gammas": c.gammas.tolist(), "speeds": c.speeds.tolist(),
            "table": c.table.tolist(), "lower": c.lower.tolist(), "upper": c.upper.tolist()}


def _model_block(model: Any) -> Any:
    if model is None:
        return None
    return {"name": model.name, "class": f"{type(model).__module__}:{type(model).__qualname__}",
            "limits": dataclasses.asdict(model.params), "state_box": _finite_box(model.state_box),
            "control_box": _finite_box(model.control_box)}


def _digest(doc: dict[str, Any]) -> str:
    body = {k: v for k, v in doc.items() if k != "sha256"}
    text = json.dumps(_to_json_tree(body), sort_keys=True, separators=(",", ":"), allow_nan=False, ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def document(e: ControllerExport) -> dict[str, Any]:
    """The JSON document of an export: format, gaitsynth version, family, inputs (unit, domain,
    fallback), outputs (unit), the status codes, readable parameters, the model and its limits,
    the controller as :func:`gaitsynth.load` rebuilds it, and a SHA-256 of all of it."""
    from .. import __version__
    doc: dict[str, Any] = {
        "format": FORMAT, "gaitsynth": __version__, "family": e.family, "name": e.name,
        "inputs": [{"name": n, "unit": UNITS[n], "domain": list(d),
                    "fallback": "v_t" if (e.family, n) == ("speed-family", "v0") else f}
                   for n, d, f in zip(e.inputs, e.domain, e.fallback)],
        "outputs": [{"name": n, "unit": UNITS[n]} for n in e.outputs],
        "status": {str(STATUS_OK): "inside the design domain",
                   str(STATUS_CLAMPED): "an input outside the design domain, clamped to its nearest edge",
                   str(STATUS_NOT_FINITE): "an input NaN or infinite, replaced by its fallback"
                                           + (" (v0: by the command v_t)" if e.family == "speed-family" else "")},
        "parameters": _parameters(e),
        "model": _model_block(e.model),
        "controller": encode(e.controller),
        "model_encoded": None if e.model is None else encode(e.model),
    }
    doc = _to_json_tree(doc)
    doc["sha256"] = _digest(doc)
    return doc


def from_document(doc: Any, *, source: str = "the document") -> ControllerExport:
    """The export a :func:`document` describes (its hash checked).

    Raises
    ------
    ParameterError
        For a document of another format or whose content does not match its hash.
    """
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CorruptFile(source, f"is not an exported gaitsynth controller (format {FORMAT!r})")
    if doc.get("sha256") != _digest(doc):
        raise CorruptFile(source, "the content does not match its sha256 (edited or damaged after export)")
    try:
        controller = decode(_from_json_tree(doc["controller"]))
        model = decode(_from_json_tree(doc["model_encoded"]))
        return ControllerExport(family=doc["family"], controller=controller, model=model, name=doc["name"],
                                domain=tuple(tuple(i["domain"]) for i in doc["inputs"]),
                                fallback=tuple(doc["inputs"][-1]["fallback"] if i["fallback"] == "v_t" else i["fallback"]
                                               for i in doc["inputs"]))
    except (KeyError, TypeError, AttributeError) as exc:
        raise CorruptFile(source, f"an incomplete exported controller ({exc})") from None


def read(path: str | Path) -> ControllerExport:
    """The export written by :func:`export` (``format="json"``) at ``path``.

    Raises
    ------
    ParameterError
        Where the file is missing, not JSON, not an export, or altered after export.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"no exported controller at {p}", parameter='path') from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorruptFile(p, f"is not JSON ({exc})") from None
    return from_document(doc, source=str(p))


# -- C99 ------------------------------------------------------------------------------------------
def c_double(x: float) -> str:
    """``x`` as a C double literal of 17 significant digits, which reads back as exactly ``x``.

    Raises
    ------
    ParameterError
        For NaN or an infinity (C99 has no literal for them).
    """
    x = float(x)
    if not math.isfinite(x):
        raise ParameterError(f"a C literal must be finite, got {x!r}", parameter='controller')
    text = format(x, ".17g")
    if not re.search(r"[.eE]", text):
        text += ".0"
    assert float(text) == x
    return text


def _c_array(values: Any) -> str:
    a = np.asarray(values, float)
    if a.ndim == 1:
        return "{" + ", ".join(c_double(v) for v in a) + "}"
    return "{\n    " + ",\n    ".join(_c_array(row) for row in a) + "}"


_GUARD = """\
/* A non-finite input is replaced by its fallback, an input outside [lo, hi] clamped to it. */
static double gs_guard(double value, double lo, double hi, double fallback, int *flags)
{
    if (!(fabs(value) <= DBL_MAX)) {    /* NaN or an infinity */
        *flags |= GS_STATUS_NOT_FINITE;
        value = fallback;
    }
    if (value < lo || value > hi) {
        *flags |= GS_STATUS_CLAMPED;
        value = fmax(lo, fmin(value, hi));
    }
    return value;
}
"""


def _c_constants(names_values: list[tuple[str, float]]) -> str:
    return "".join(f"static const double {n} = {c_double(v)};\n" for n, v in names_values)


def _c_accessors(params: str, call: str, outputs: tuple[str, ...]) -> str:
    """The C functions ``double gs_<output>(<params>, int *status)``, one per output of
    ``gs_controls(<call>, u)``: each returns its entry of ``u`` and sets the status."""
    return "".join(f"""
double gs_{name}({params}, int *status)
{{
    double u[{len(outputs)}];
    int flags = gs_controls({call}, u);
    if (status) *status = flags;
    return u[{k}];
}}
""" for k, name in enumerate(outputs))


def _c_step_push(e: ControllerExport) -> tuple[str, str, str]:
    s, p = e.controller.step, e.controller.push
    (lo, hi), = e.domain
    consts = _c_constants([("GS_V0_MIN", lo), ("GS_V0_MAX", hi), ("GS_V0_FALLBACK", e.fallback[0]),
                           ("GS_V_STAR", s.v_star), ("GS_X_STAR", s.x_star), ("GS_ALPHA_LEFT", s.alpha_left),
                           ("GS_ALPHA_RIGHT", s.alpha_right), ("GS_P_STAR", p.p_star), ("GS_ALPHA_P", p.alpha_p),
                           ("GS_P0", p.p0), ("GS_BETA_P", p.beta_p)])
    decls = ("/* Step size x (eq. 6.10) and push-off p (eq. 6.12) at the midstance velocity v0. */\n"
             "double gs_step_size(double v0, int *status);\n"
             "double gs_push_off(double v0, int *status);\n"
             "/* Both: u[0] = x, u[1] = p; returns the status. */\n"
             "int gs_controls(double v0, double u[2]);\n")
    body = """\
double gs_step_size(double v0, int *status)
{
    int flags = GS_STATUS_OK;
    double v = gs_guard(v0, GS_V0_MIN, GS_V0_MAX, GS_V0_FALLBACK, &flags);
    double d = v - GS_V_STAR;
    double x = GS_X_STAR + (d < 0.0 ? -GS_ALPHA_LEFT * d : GS_ALPHA_RIGHT * d);
    if (status) *status = flags;
    return x;
}

double gs_push_off(double v0, int *status)
{
    int flags = GS_STATUS_OK;
    double v = gs_guard(v0, GS_V0_MIN, GS_V0_MAX, GS_V0_FALLBACK, &flags);
    double p = fmax(fmin(GS_P_STAR - GS_ALPHA_P * (v - GS_V_STAR), GS_P0 - GS_BETA_P * v), 0.0);
    if (status) *status = flags;
    return p;
}

int gs_controls(double v0, double u[2])
{
    int flags;
    u[0] = gs_step_size(v0, &flags);
    u[1] = gs_push_off(v0, &flags);
    return flags;
}
"""
    return consts, decls, body


def _c_speed_family(e: ControllerExport) -> tuple[str, str, str]:
    c = e.controller
    (vlo, vhi), (tlo, thi) = e.domain
    consts = _c_constants([("GS_V0_MIN", vlo), ("GS_V0_MAX", vhi), ("GS_VT_MIN", tlo), ("GS_VT_MAX", thi),
                           ("GS_VT_FALLBACK", e.fallback[1])])
    consts += f"#define GS_DEGREE {int(c.degree)}\n"
    consts += ("/* theta_j(v_t) = sum_i GS_COEF[j][i] v_t^i, j: x_star, p_star, alpha, alpha_p, p0, beta_p */\n"
               f"static const double GS_COEF[6][GS_DEGREE + 1] = {_c_array(np.asarray(c.coef, float).reshape(6, -1))};\n")
    decls = ("/* Step size x and push-off p at the midstance velocity v0 and the commanded speed v_t (Sec. 6.5).\n"
             "   A non-finite v0 is replaced by v_t (the command's own nominal gait). */\n"
             "double gs_step_size(double v0, double v_t, int *status);\n"
             "double gs_push_off(double v0, double v_t, int *status);\n"
             "/* Both: u[0] = x, u[1] = p; returns the status. */\n"
             "int gs_controls(double v0, double v_t, double u[2]);\n")
    body = """\
static double gs_theta(int j, double vt)
{
    double sum = 0.0, power = 1.0;
    int i;
    for (i = 0; i <= GS_DEGREE; ++i) {
        sum += GS_COEF[j][i] * power;
        power *= vt;
    }
    return sum;
}

int gs_controls(double v0, double v_t, double u[2])
{
    int flags = GS_STATUS_OK;
    double vt = gs_guard(v_t, GS_VT_MIN, GS_VT_MAX, GS_VT_FALLBACK, &flags);
    double v = gs_guard(v0, GS_V0_MIN, GS_V0_MAX, vt, &flags);
    u[0] = gs_theta(0, vt) + gs_theta(2, vt) * fabs(v - vt);
    u[1] = fmax(fmin(gs_theta(1, vt) - gs_theta(3, vt) * (v - vt), gs_theta(4, vt) - gs_theta(5, vt) * v), 0.0);
    return flags;
}
"""
    return consts, decls, body + _c_accessors("double v0, double v_t", "v0, v_t", ("step_size", "push_off"))


def _c_explicit(e: ControllerExport) -> tuple[str, str, str]:
    c = e.controller
    (glo, ghi), (vlo, vhi) = e.domain
    nl, ns = len(c.gammas), len(c.speeds)
    consts = _c_constants([("GS_GAMMA_MIN", glo), ("GS_GAMMA_MAX", ghi), ("GS_GAMMA_FALLBACK", e.fallback[0]),
                           ("GS_V_MIN", vlo), ("GS_V_MAX", vhi), ("GS_V_FALLBACK", e.fallback[1])])
    consts += (f"#define GS_LEANS {nl}\n#define GS_SPEEDS {ns}\n"
               f"static const double GS_GAMMAS[GS_LEANS] = {_c_array(c.gammas)};\n"
               f"static const double GS_SPEED_NODES[GS_SPEEDS] = {_c_array(c.speeds)};\n"
               f"static const double GS_LOWER[3] = {_c_array(c.lower)};\n"
               f"static const double GS_UPPER[3] = {_c_array(c.upper)};\n"
               "/* GS_TABLE[i][j] = (x, z, p) planned at (GS_GAMMAS[i], GS_SPEED_NODES[j]) */\n"
               "static const double GS_TABLE[GS_LEANS][GS_SPEEDS][3] = {\n"
               + ",\n".join("  {" + ", ".join(_c_array(cell) for cell in row) + "}" for row in c.table)
               + "};\n")
    decls = ("/* The controls (x, z, p) of the next step at the midstance state (gamma, v) of the 3D IP:\n"
             "   bilinear interpolation in the table of planned first steps, clipped to the control box. */\n"
             "int gs_controls(double gamma, double v, double u[3]);\n"
             "double gs_step_size(double gamma, double v, int *status);\n"
             "double gs_step_width(double gamma, double v, int *status);\n"
             "double gs_push_off(double gamma, double v, int *status);\n")
    body = """\
/* The cell of a node coordinate f = (value - first) / spacing, clamped to [0, nodes - 1]. */
static int gs_cell(double f, int nodes, double *frac)
{
    int i;
    f = fmin(fmax(f, 0.0), (double)(nodes - 1));
    i = (int)f;
    if (i > nodes - 2) i = nodes - 2;
    *frac = f - (double)i;
    return i;
}

int gs_controls(double gamma, double v, double u[3])
{
    int flags = GS_STATUS_OK, i, j, k;
    double a, b;
    double g = gs_guard(gamma, GS_GAMMA_MIN, GS_GAMMA_MAX, GS_GAMMA_FALLBACK, &flags);
    double s = gs_guard(v, GS_V_MIN, GS_V_MAX, GS_V_FALLBACK, &flags);
    i = gs_cell((g - GS_GAMMAS[0]) / (GS_GAMMAS[1] - GS_GAMMAS[0]), GS_LEANS, &a);
    j = gs_cell((s - GS_SPEED_NODES[0]) / (GS_SPEED_NODES[1] - GS_SPEED_NODES[0]), GS_SPEEDS, &b);
    for (k = 0; k < 3; ++k) {
        double w = (1.0 - a) * (1.0 - b) * GS_TABLE[i][j][k] + a * (1.0 - b) * GS_TABLE[i + 1][j][k]
                 + (1.0 - a) * b * GS_TABLE[i][j + 1][k] + a * b * GS_TABLE[i + 1][j + 1][k];
        u[k] = fmin(fmax(w, GS_LOWER[k]), GS_UPPER[k]);
    }
    return flags;
}
"""
    return consts, decls, body + _c_accessors("double gamma, double v", "gamma, v", ("step_size", "step_width", "push_off"))


def c_sources(e: ControllerExport, *, digest: str | None = None) -> tuple[str, str]:
    """The C99 header and source of an export (``<name>.h``, ``<name>.c``).

    The source includes only ``<float.h>`` and ``<math.h>`` (``fabs``, ``fmin``, ``fmax``),
    holds every parameter and table as ``static const`` data, and allocates nothing.
    """
    from .. import __version__
    digest = digest or document(e)["sha256"]
    consts, decls, body = {"step-push": _c_step_push, "speed-family": _c_speed_family,
                           "explicit-3d": _c_explicit}[e.family](e)
    guard = e.name.upper() + "_H"
    domain = "; ".join(f"{n} in [{c_double(lo)}, {c_double(hi)}] (fallback {c_double(f)})"
                       for n, (lo, hi), f in zip(e.inputs, e.domain, e.fallback))
    model = "unspecified" if e.model is None else f"{e.model.name} {dataclasses.asdict(e.model.params)}"
    banner = (f"/* {e.name}: a {e.family} controller exported by gaitsynth {__version__} (sha256 {digest}).\n"
              f"   Designed for the model {model}.\n"
              f"   Design domain: {domain}.\n"
              "   Units: non-dimensional (mass m, leg length l, time sqrt(l/g); thesis Sec. 3.1).\n"
              "   Status bits: GS_STATUS_CLAMPED an input outside the domain was clamped to it;\n"
              "   GS_STATUS_NOT_FINITE an input NaN or infinite was replaced by its fallback.\n"
              "   C99, no allocation, libm: fabs, fmin, fmax.  Build without -ffast-math. */\n")
    header = (banner + f"#ifndef {guard}\n#define {guard}\n\n"
              "#define GS_STATUS_OK 0\n#define GS_STATUS_CLAMPED 1\n#define GS_STATUS_NOT_FINITE 2\n"
              f'#define GS_CONTROLLER_SHA256 "{digest}"\n\n'
              "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n" + decls +
              "\n#ifdef __cplusplus\n}\n#endif\n\n" + f"#endif /* {guard} */\n")
    source = (banner + f'#include "{e.name}.h"\n\n#include <float.h>\n#include <math.h>\n\n' + consts + "\n"
              + _GUARD + "\n" + body)
    return header, source


def export(controller: Any, path: str | Path, *, format: str = "json", model: Any = None, domain: Any = None,
           name: str | None = None) -> list[Path]:
    """Write a controller for use outside gaitsynth: a JSON document (``format="json"``; read back
    with :func:`gaitsynth.load`) or a C99 header and source (``format="c"``).

    Parameters
    ----------
    controller : Controller, ParetoPoint, MostRobust, SpeedFamily, ExplicitController or ControllerExport
        What to export (see :func:`describe`).
    path : str or Path
        The file (``.json`` is added for JSON) or, for C, the stem of ``<stem>.h`` and ``<stem>.c``
        (whose name is also the C base name unless ``name`` is given).
    format : {"json", "c"}
        The output.
    model, domain, name
        As for :func:`describe` (unused when ``controller`` is a ControllerExport).

    Returns
    -------
    list of Path
        The files written (each atomically).

    Raises
    ------
    ParameterError
        For an unknown format or a controller :func:`describe` refuses.
    """
    if format not in ("json", "c"):
        raise ParameterError(f"format must be 'json' or 'c', got {format!r}", parameter='format', allowed="'json' or 'c'")
    p = Path(path)
    stem = p.with_suffix("") if p.suffix in (".json", ".c", ".h") else p
    if isinstance(controller, ControllerExport):
        e = controller if name is None else dataclasses.replace(controller, name=name)
    else:
        default = stem.name if format == "c" and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", stem.name) else None
        e = describe(controller, model=model, domain=domain, name=name or default)
    doc = document(e)
    if format == "json":
        out = stem.with_name(stem.name + ".json")
        atomic_write_text(out, json.dumps(doc, indent=1, allow_nan=False) + "\n")
        return [out]
    header, source = c_sources(e, digest=doc["sha256"])
    h, c = stem.with_name(e.name + ".h"), stem.with_name(e.name + ".c")
    atomic_write_text(h, header)
    atomic_write_text(c, source)
    return [h, c]


# -- checking the C against Python -----------------------------------------------------------------
_HARNESS = r"""
#include <stdio.h>
#include <string.h>
#include "%(name)s.h"
/* stdin: n, then n rows of %(nin)d doubles; stdout: per row, each single-output function's value
   and status, in the order of the outputs; exit 3 where gs_controls disagrees with them. */
int main(void)
{
    unsigned long long n, r;
    if (fread(&n, sizeof n, 1, stdin) != 1) return 1;
    for (r = 0; r < n; ++r) {
        double in[%(nin)d], u[%(nout)d], out[2 * %(nout)d];
        int status, k, all;
        if (fread(in, sizeof(double), %(nin)d, stdin) != %(nin)d) return 1;
        %(calls)s
        all = gs_controls(%(args)s, u);
        for (k = 0; k < %(nout)d; ++k) {
            if (memcmp(&u[k], &out[2 * k], sizeof(double)) != 0 || (double)all != out[2 * k + 1]) return 3;
        }
        if (fwrite(out, sizeof(double), 2 * %(nout)d, stdout) != 2 * %(nout)d) return 2;
    }
    return 0;
}
"""

_FUNCTIONS = {"step-push": ("gs_step_size", "gs_push_off"), "speed-family": ("gs_step_size", "gs_push_off"),
              "explicit-3d": ("gs_step_size", "gs_step_width", "gs_push_off")}

SPECIAL_INPUTS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, -5e-324, 1e308, -1e308, 1.7976931348623157e308,
                  -1.7976931348623157e308, 1e-300)
"""Inputs every check includes: NaN, the infinities, signed zeros, subnormals, the largest doubles."""


def check_inputs(e: ControllerExport, n: int = 10_000) -> list[np.ndarray]:
    """At least ``n`` input tuples of an export: a sweep across each input's domain and a quarter
    of its width beyond both ends, the domain's edges and their neighbouring doubles, the nodes
    of its table or v*, and :data:`SPECIAL_INPUTS` (for two inputs: the grid of two such axes)."""
    def axis(lo: float, hi: float, k: int, extra: Any = ()) -> np.ndarray:
        w = hi - lo
        edges = [lo, hi, np.nextafter(lo, -np.inf), np.nextafter(lo, np.inf), np.nextafter(hi, -np.inf),
                 np.nextafter(hi, np.inf)]
        for x in extra:
            edges += [x, np.nextafter(x, -np.inf), np.nextafter(x, np.inf)]
        return np.concatenate([np.linspace(lo - 0.25 * w, hi + 0.25 * w, k), edges, SPECIAL_INPUTS])
    c = e.controller
    if e.family == "step-push":
        return [axis(*e.domain[0], n, (c.step.v_star,))]
    k = max(2, int(math.ceil(math.sqrt(n))))
    first = axis(*e.domain[0], k, np.asarray(getattr(c, "gammas", [])))
    second = axis(*e.domain[1], k, np.asarray(c.speeds if e.family == "explicit-3d" else c.targets))
    A, B = np.meshgrid(first, second, indexing="ij")
    return [A.ravel(), B.ravel()]


def check_c(e: ControllerExport, folder: str | Path, *, inputs: list[np.ndarray] | None = None,
            compiler: str | None = None, flags: tuple[str, ...] = ()) -> dict[str, Any]:
    """Compile the export's C (C99, warnings as errors) with a harness in ``folder`` and compare it
    with :meth:`ControllerExport.evaluate` on ``inputs`` (default :func:`check_inputs`).

    Parameters
    ----------
    e : ControllerExport
        The export.
    folder : str or Path
        Where the sources and the program are written (made if missing).
    inputs : list of arrays, optional
        One array per input.
    compiler : str, optional
        The C compiler (default ``$CC``, ``cc`` or ``gcc``).
    flags : tuple of str
        Extra compiler flags (e.g. ``-fsanitize=undefined``).

    Returns
    -------
    dict
        ``inputs`` (the count), ``max_error`` per output, ``identical`` (bit for bit),
        ``status_mismatches``, ``nonfinite_outputs``, and the program's outputs as ``outputs``
        (n, 2 per output: value, status).

    Raises
    ------
    ParameterError
        Where no compiler is found, the code does not compile, or the program fails.
    """
    import subprocess

    from ..regions.plane.multistep import find_compiler
    cc = compiler or find_compiler()
    if cc is None:
        raise CompilerNotFound("no C compiler found ($CC, cc or gcc) to check the exported C")
    folder = Path(folder)
    export(e, folder / e.name, format="c")
    nin, nout = len(e.inputs), len(e.outputs)
    args = ", ".join(f"in[{k}]" for k in range(nin))
    calls = " ".join(f"out[{2 * k}] = {f}({args}, &status); out[{2 * k + 1}] = status;"
                     for k, f in enumerate(_FUNCTIONS[e.family]))
    atomic_write_text(folder / "harness.c", _HARNESS % {"name": e.name, "nin": nin, "nout": nout, "calls": calls,
                                                        "args": args})
    exe = folder / "harness"
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-Wshadow", "-Wconversion", *flags,
           "-I", str(folder), str(folder / f"{e.name}.c"), str(folder / "harness.c"), "-o", str(exe), "-lm"]
    built = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if built.returncode != 0:
        raise GaitsynthError(f"the exported C did not compile with {cc}: {built.stderr.strip()[-300:]}")
    ins = inputs if inputs is not None else check_inputs(e)
    rows = np.stack([np.asarray(a, float) for a in ins], 1).astype("<f8")
    done = subprocess.run([str(exe)], input=np.array([len(rows)], "<u8").tobytes() + rows.tobytes(),
                          capture_output=True, check=False)
    if done.returncode != 0:
        why = " (gs_controls disagrees with the single-output functions)" if done.returncode == 3 else ""
        raise GaitsynthError(f"the check program exited with status {done.returncode}{why}")
    got = np.frombuffer(done.stdout, "<f8").reshape(len(rows), 2 * nout)
    want, status = e.evaluate(*(rows[:, k] for k in range(nin)))
    return {"inputs": len(rows),
            "max_error": {n: float(np.max(np.abs(got[:, 2 * k] - w))) for k, (n, w) in enumerate(zip(e.outputs, want))},
            "identical": bool(all(np.array_equal(got[:, 2 * k], w) for k, w in enumerate(want))),
            "status_mismatches": int(sum(np.sum(got[:, 2 * k + 1] != status) for k in range(nout))),
            "nonfinite_outputs": int(np.sum(~np.isfinite(got[:, 0::2]))), "outputs": got}
