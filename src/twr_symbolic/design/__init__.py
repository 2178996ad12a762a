"""The design: analysis, controllers and estimators, from the model.

``lie``            Lie derivative and bracket, relative degree, involutivity
``flatness``       flat output, eq. (23), reference state, feed-forward, flat tracking
``lqr``            continuous and sampled LQR (numbers only, no SymPy)
``riccati``        Riccati solutions polished in extended precision (the same on every machine)
``backstepping``   recursive backstepping with Lyapunov certificates
``options``        the default gains and the design options' checks
``controllers``    every design for one parameter set, with the default gains
``estimators``     the complementary, steady-state Kalman and extended Kalman filters
"""
