"""Case files (TOML): a model, its test data, solver options and staged updates.

::

    model = "frame.bdf"        # or example = "ladder-frame", or matrices = "CASEDIR"
    test = "modes.uff"         # or a test.json; paths are relative to the case file
    modes = [1, 2, 3]          # optional: test modes used (1-based numbers of the test file)
    sigma_omega = 0.3376       # optional noise model, rad/s (Eq. A1)
    expected_mac = 0.999       # optional (Eq. A2)
    description = "..."        # optional free text

    [example_options]          # optional keyword arguments of the example builder
    n_stories = 5              #   (shear-building)

    [solver]                   # optional: method, beta, weighting, max_iter, tol
    method = "gauss-newton"

    [uff]                      # optional, UFF test files only
    sign_map = [[12, "uz", -1], ["ry", -1]]     # (node, direction) or direction: sign
    direction_map = [["uy", "uz"], [7, "ux", "-uy"]]

    [truth]                    # optional: true parameter values (synthetic data)
    I1 = 0.94

    [[parameter]]              # see "Parameters" below
    name = "I1"
    prior_cov = 0.03

    [[stage]]                  # optional staged updates (the paper's LADDER, Sec. V.B)
    name = "joint rotations"
    parameters = ["K_thx", "K_thy", "K_thz"]
    modes = [1, 2, 3, 4, 5, 6, 7, 8]
    reduction = "guyan"        # "guyan", "craig-bampton" (with n_modes = k) or "none"
    extra_dofs = ["rx", [3005, "ry"]]           # kept DOFs besides the sensors (projected)
    method = "gauss-newton"    # any [solver] key overrides [solver] for this stage

Parameters
----------
Built-in examples (``example = ...``)
    Without ``[[parameter]]`` the example's own parameters are used, with
    their priors.  With it, exactly the listed parameters are updated: an
    entry ``name = "I1"`` takes the example's parameter of that name,
    ``parameter = "K_thx"`` with ``name = "Kr"`` takes it under a new name,
    and ``property`` with ``group`` (or ``elements``) defines a new one (a
    multiplier of that property, see :mod:`bayesupdate.fem.model`).
    ``prior_cov`` (prior COV, a fraction), ``initial`` (prior mean and
    starting value) and ``description`` override the example's values; a new
    parameter without ``prior_cov`` has no prior.  Example parameters that are
    not listed are held at their initial values (dropped from the model when
    that value is 1, the nominal property, else frozen with
    :meth:`ParametricModel.fixed`).
Matrix cases (``matrices = ...``)
    Entries select, rename (``parameter``) and re-prior existing parameters
    of ``parameters.csv``; the others are held at their initial values.  The
    case's ``test.json`` is the default test.
Bulk data (``model = "x.bdf"``)
    Entries ``name, card, id, field`` (and optional ``initial``,
    ``prior_cov``, ``description``) are passed as dictionaries to
    ``bayesupdate.io.nastran.read_bdf_model(path, parameters=[...])``.

Stages
------
:func:`bayesupdate.workflows.staged.run_stages` runs the stages in order (this
package only reads them).  The free parameters of a stage are its
``parameters``; every other parameter is held at its current value
(the initial value, or the estimate of the last stage that freed it) through
:meth:`ParametricModel.fixed`.  A stage uses its ``modes`` (numbers of the
test file, among those selected by the top-level ``modes``; default all) and
its ``reduction``: ``"guyan"`` or ``"craig-bampton"`` update a model reduced
to the measured DOFs plus ``extra_dofs`` (and ``n_modes`` fixed-interface
modes) with :func:`bayesupdate.kernel.reduced.reduce_for_update`, its basis computed
at the stage's starting point; ``"none"`` updates the full model and
projects the unmeasured DOFs (Eq. 12).  Each stage starts from the previous
stage's estimates but keeps the ORIGINAL prior (mean and covariance) of the
case: the previous posterior already contains the information of the modes it
used, and the stages of Sec. V.B reuse those modes (1–8, then 1–9, then
1–12), so using it as the next prior would count the same data twice and
report intervals that are too narrow.  The covariance of a stage is that of
its free parameters given the held ones at their point values (conditional,
not marginal).  Without ``[[stage]]`` there is one stage, ``"all"``: every
parameter, every selected mode, no reduction.

Every problem is one :class:`CaseFileError` line that names the case file and
the bad key or value.
"""

from ...estimate.stages import CaseFileError, CaseSpec, SolverOptions, Stage
from .models import bulk_parameter_specs
from .read import load_case_any, read_case_file
from .testdata import require_test_data

__all__ = [
    "bulk_parameter_specs",
    "require_test_data",
    "CaseFileError", "CaseSpec", "SolverOptions", "Stage", "load_case_any", "read_case_file",
]
