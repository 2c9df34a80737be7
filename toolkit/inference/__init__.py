"""Inference: informative fragments, per-subject Bayes, and the comparison with behaviour.

The seed's Section 6: a fragment's binary feature in an image is whether the maximum absolute
normalised cross-correlation reaches the fragment's threshold; p(F|C) is the fraction of a
category's training images with F = 1, counted over exactly the images a subject was exposed
to; p(C|F) is proportional to p(C) p(F|C). Data flow::

    training images --candidates/ncc_max--> scores --best_threshold/select_greedy--> Selection
    Selection + images shown --ncc_max/binary (FeatureCache)--> features per image sha256
    trial table + features --likelihoods/posteriors--> model choices --analyze--> tables
    tables --write_report--> CSV + PNG + index.html

Modules
-------
fragments
    :class:`~toolkit.inference.fragments.Fragment`, batched FFT :func:`ncc_max`,
    :func:`binary` features, the on-disk :class:`FeatureCache`, PNG to luminance.
informativeness
    Candidate fragments, mutual information, MI-maximising thresholds, Ullman's greedy
    max-min selection, matched uninformative controls, :class:`Selection` files, the
    fragments figure (the seed's Figure 8).
bayes
    Exact p(F|C) as Fractions (optional add-alpha smoothing), flat/exposure priors,
    posteriors for one fragment or naive Bayes over several, MAP choices, and the
    trial-by-trial ideal learner.
behaviour
    Accuracy, choice agreement (Clopper-Pearson), error consistency (Cohen's kappa), the
    softmax-with-lapse link fitted by maximum likelihood with profile intervals, and
    chance/prototype baselines by AIC/BIC; one row per subject plus a pooled row.
report
    The HTML report (CSV tables, PNG figures, ``index.html``) and its plots.

Importing this package loads neither matplotlib nor OpenCV; the figures import matplotlib
when drawn.
"""
