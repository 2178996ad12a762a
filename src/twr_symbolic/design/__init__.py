"""The design: analysis and controllers, from the model.

``lie``            Lie derivative and bracket, relative degree, involutivity
``flatness``       flat output, eq. (23), reference state, feed-forward, flat tracking
``lqr``            continuous and sampled LQR (numbers only, no SymPy)
``backstepping``   recursive backstepping with Lyapunov certificates
``controllers``    every design for one parameter set, with the default gains
"""
