"""Predictive-control numerics: model, linearization, discretization, prediction, solve; GPC, PSD, observer.

Arrays and plain parameters in, arrays out: nothing here knows about configs, files or plots.
"""
