import numpy as np
import pytest
from gaitsynth.models import IP2D, LIP2D, ranger_model
from hypothesis import settings as hypothesis_settings

# property tests draw the same examples on every run (CI must not pass or fail by chance); explore
# further with `pytest --hypothesis-seed=N` or by loading the "explore" profile
hypothesis_settings.register_profile("gaitsynth", derandomize=True)
hypothesis_settings.register_profile("explore", derandomize=False)
hypothesis_settings.load_profile("gaitsynth")

MODEL_VARIANTS = {
    "ip2d": lambda: IP2D(),
    "ip2d-limited": lambda: IP2D(p_max=0.25, t_min=0.5, x_max=1.0),
    "ranger": lambda: ranger_model(),
    "lip2d": lambda: LIP2D(),
    "lip2d-tmin": lambda: LIP2D(l_max=1.2, t_min=0.5),
    "lip2d-unbounded": lambda: LIP2D(l_max=float("inf")),
}


@pytest.fixture(params=sorted(MODEL_VARIANTS))
def model(request):
    return MODEL_VARIANTS[request.param]()


def sample_box(model, n, rng, *, margin=0.0):
    """Uniform samples of (state, control) over a finite version of the model's boxes."""
    finite_hi = {"v0": 1.5, "x": 2.0, "p": 0.6, "t": 1.6}
    lo = np.r_[model.state_box.lo, model.control_box.lo]
    hi = np.r_[model.state_box.hi, model.control_box.hi]
    names = model.state_names + model.control_names
    hi = np.array([h if np.isfinite(h) else finite_hi[nm] for h, nm in zip(hi, names)])
    span = hi - lo
    z = rng.uniform(lo - margin * span, hi + margin * span, size=(n, len(names)))
    ns = len(model.state_names)
    return z[:, :ns], z[:, ns:]


def feasible_steps(model, n, rng, *, v0_min=0.05):
    s, u = sample_box(model, 40 * n, rng)
    keep = model.step(s, u).ok & (s[:, 0] >= v0_min)
    s, u = s[keep][:n], u[keep][:n]
    assert len(s) == n, "not enough feasible random steps"
    return s, u
