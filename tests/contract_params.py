"""Small parameters of the methods for the contract tests, as scikit-learn's own tests fit tiny
estimators: those tests check what a model does with its data, its files and its synthesizer,
not how accurate a default-size fit is. Only ``guided`` needs them (every other method fits a
small real database in well under a second at its defaults); the slow tier trains every method
at its defaults (tests/test_methods.py)."""

#: ``{method: parameters}``: two members keep the stacked networks' shapes of the default
#: (the simulated copies guided trains on are the database's: ``copies=1`` where they matter).
SMALL_PARAMS = {"guided": {"members": 2, "hidden": 16, "epochs": 1, "ahead_members": 1,
                           "ahead_epochs": 1}}


def small_params(method):
    """The contract tests' parameters of ``method`` (``{}``: its defaults) -> a new dict."""
    return dict(SMALL_PARAMS.get(method, {}))
