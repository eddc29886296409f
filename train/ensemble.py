"""Ensembles: one model folder whose angles are the mean of several trained models'."""

from __future__ import annotations

import copy
from typing import Sequence

from stereohead.errors import UserError
from stereohead.model.folder import check_shift
from stereohead.model.loading import PoseModel
from stereohead.model.networks import (
    PoseEnsemble,
    describe_network,
)

__all__ = ["ensemble_models"]


def ensemble_models(models: Sequence[PoseModel], *, mirror_average: bool | None = None,
                    shift_average: int | None = None, sources: Sequence[str] | None = None) -> PoseModel:
    """One model that averages the angles of several trained models.

    Parameters
    ----------
    models : sequence of PoseModel
        At least two, trained for the same input kind and angle ranges (their
        nets may differ: seeds, data, sizes, perceptrons and CNNs).
    mirror_average, shift_average : optional
        Test-time averaging of the ensemble (:class:`TestTimeAverage`); by default
        the members', which must then agree.
    sources : sequence of str, optional
        Where each member came from (model folders), recorded in the metadata.

    Returns
    -------
    PoseModel
        ``metadata["training"]["members"]`` holds each member's training section
        (config, data, validation figures) and source.
    """
    models = list(models)
    if len(models) < 2:
        raise UserError(f"an ensemble needs at least two models, got {len(models)}")
    kinds = {m.inputs for m in models}
    if len(kinds) != 1:
        raise UserError(f"the models take different inputs ({', '.join(sorted(kinds))}); an ensemble needs one kind")
    ranges = [m.metadata["outputs"]["ranges"] for m in models]
    if any(r != ranges[0] for r in ranges):
        raise UserError(f"the models were trained for different angle ranges: {ranges}")
    settings = {}
    for name, given in (("mirror_average", mirror_average), ("shift_average", shift_average)):
        values = {getattr(m, name) for m in models}
        if given is None and len(values) > 1:
            raise UserError(f"the models differ in {name} ({sorted(values)}); say which the ensemble uses")
        settings[name] = values.pop() if given is None else given
    sources = list(sources) if sources is not None else [None] * len(models)
    if len(sources) != len(models):
        raise UserError(f"{len(sources)} sources for {len(models)} models")
    net = PoseEnsemble([copy.deepcopy(m.net) for m in models])
    metadata = describe_network(net, models[0].inputs)
    metadata["inference"] = {"mirror_average": bool(settings["mirror_average"]),
                             "shift_average": check_shift(settings["shift_average"], "shift_average")}
    metadata["training"] = {"members": [{"source": src, "weights_sha256": m.metadata.get("weights", {}).get("sha256"),
                                         **m.metadata.get("training", {})} for m, src in zip(models, sources)]}
    metadata["versions"] = models[0].metadata.get("versions", {})
    return PoseModel(net, metadata)
