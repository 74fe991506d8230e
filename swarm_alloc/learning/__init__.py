"""Learning the operator: the inverse TP and everything that measures it (pure core: no I/O).

    estimators/          the inverse-TP learners behind one protocol (``make_estimator``): the seed's eq. (14)
                         and the posterior learner
    simulated_operator   an operator with a hidden matrix C* who rates, compares and corrects plans (errors,
                         tolerance, drift)
    presets              preset models: which model kept from earlier sessions the operator's answers fit
    value_model          the a-priori matrix C0 from the mission's geometry and energy model
    protocol             DESIGN §5's benchmark situations, truths and priors
    scores               held-out coincidence, regret and angle
    audit                the supervisor's check of an operator's ratings

Imports: ``tp`` and ``mission`` only (the rounds that drive the decision core live in ``planning``, above).
"""
