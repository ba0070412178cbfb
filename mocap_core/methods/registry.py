"""The methods a model can be trained with: one declarative entry per ``--method`` name.

Each :class:`MethodSpec` names a model class, the parameters its name fixes (``pca`` is the
``lle`` model with ``embedding='pca'``) and the parameters exposed to users. Everything that
offers methods is generated from :data:`METHODS`: the command line's ``train`` options and their
help (``commands/model.py``), the Blender add-on's training fields (``addon/properties.py``,
``addon/training.py``, the Model panel) and the tests that run for every method. Kinds, bounds,
units and help of the parameters come from the model class's ``params``
(:class:`~.params.Param`), defaults from its constructor.

Adding a method: a module with an :class:`~.estimator.Estimator` subclass, and one entry here.
"""

from dataclasses import dataclass, field

from .baselines import MeanPoseModel, NearestNeighbourModel
from .guided import GuidedModel
from .manifold import ManifoldModel
from .matching import MotionMatchingModel
from .params import ParamError
from .parts import PartsModel
from .windowed import WindowedKNNModel


@dataclass(frozen=True)
class Option:
    """One parameter of a method exposed to users: ``name`` (the constructor's), ``flag`` (the
    command-line spelling, without ``--``), its :class:`~.params.Param` and ``default``."""

    name: str
    param: object
    default: object

    @property
    def flag(self):
        """``n_components`` -> ``components``, ``rbf_centers`` -> ``rbf-centers``."""
        return self.name.removeprefix("n_").replace("_", "-")

    @property
    def label(self):
        """A short title: the declaration's, else from the flag (``"Components"``), with the
        unit: ``"Lead (s)"``."""
        title = self.param.label or self.flag.replace("-", " ").title()
        return f"{title} ({self.param.unit})" if self.param.unit else title


@dataclass(frozen=True)
class MethodSpec:
    """A ``--method``: ``name``, the ``model`` class, a one-line ``summary``, ``fixed``
    parameters (set by the name, never by users) and the ``exposed`` parameter names."""

    name: str
    model: type
    summary: str
    fixed: dict = field(default_factory=dict)
    exposed: tuple = ()

    def options(self):
        """The exposed parameters as :class:`Option` s, in order."""
        defaults = self.model.defaults()
        return [Option(name, self.model.params[name], defaults[name]) for name in self.exposed]

    def create(self, **params):
        """An unfitted model with ``params`` and the fixed ones; ValueError for a fixed
        parameter given another value."""
        for name, value in self.fixed.items():
            if params.get(name, value) != value:
                raise ValueError(f"method {self.name!r} fixes {name}={value!r}, got "
                                 f"{params[name]!r}")
        return self.model(**{**params, **self.fixed})

    def check_params(self, params):
        """Check ``params`` (``{name: value}``) as a training of this method may be given them:
        each a parameter of the model, none of the fixed ones set otherwise, each value within
        its declaration -> ParamError naming the first that is not."""
        declared = self.model.params
        for name, value in params.items():
            if name not in declared:
                raise ParamError(name, f"method {self.name!r} has no such parameter (its "
                                       f"parameters: {', '.join(declared)})")
            if name in self.fixed and value != self.fixed[name]:
                raise ParamError(name, f"method {self.name!r} fixes it to "
                                       f"{self.fixed[name]!r}")
            declared[name].validate(name, value)

    def describes(self, model):
        """True when ``model`` is of this method: its class, and the fixed parameters."""
        return type(model) is self.model and all(
            getattr(model, name) == value for name, value in self.fixed.items())


#: Method name -> :class:`MethodSpec` (``--method``), the default first.
METHODS = {spec.name: spec for spec in (
    MethodSpec("guided", GuidedModel, "part-based motion matching guided by a learned pose "
               "network over causal sensor feature windows (the default)",
               exposed=("members", "hidden", "epochs", "prior_weight", "network_weight")),
    MethodSpec("parts", PartsModel, "motion matching with the lower body matched on the leg "
               "sensors alone", exposed=("context_weight",)),
    MethodSpec("match", MotionMatchingModel, "temporal motion matching on tilt-aware sensor "
               "features", exposed=("n_components", "n_candidates", "n_blend", "lead",
                                    "smoothing")),
    MethodSpec("lle", ManifoldModel, "the paper's model: LLE of the poses, Gaussian mixture "
               "clusters, one Gaussian RBF network per cluster", fixed={"embedding": "lle"},
               exposed=("n_components", "n_neighbors", "n_clusters", "rbf_centers",
                        "regularization")),
    MethodSpec("pca", ManifoldModel, "the same with PCA, the paper's linear baseline",
               fixed={"embedding": "pca"},
               exposed=("n_components", "n_clusters", "rbf_centers", "regularization")),
    MethodSpec("knn", NearestNeighbourModel, "nearest neighbours in sensor space",
               exposed=("n_neighbors", "weights")),
    MethodSpec("wknn", WindowedKNNModel, "nearest neighbours on a window of recent sensor "
               "frames", exposed=("window", "stride", "n_neighbors", "smoothing")),
    MethodSpec("mean", MeanPoseModel, "the mean pose"),
)}

#: The product's default method (CLI, add-on, demo): per-part motion matching guided by a
#: learned pose network, the most accurate method on the validation takes and in
#: cross-validation (README).
DEFAULT_METHOD = "guided"

#: The mean-pose baseline's method name (always in comparison tables).
MEAN_METHOD = "mean"


def create_model(method, **params):
    """An unfitted model of ``method`` (a key of :data:`METHODS`) with ``params``."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    return METHODS[method].create(**params)


def method_of(model):
    """The ``--method`` name of ``model``; ValueError if no entry describes it."""
    for spec in METHODS.values():
        if spec.describes(model):
            return spec.name
    raise ValueError(f"{model!r} is not a model of any method ({', '.join(METHODS)})")
