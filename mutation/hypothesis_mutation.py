"""
The ``mutation`` hypothesis profile: a pytest plugin loaded with ``-p hypothesis_mutation``.

Under a mutant the suite is run hundreds of times: the examples stay the derandomized
ones of ``make test`` (a mutant is killed by the same draws a regression would be), but a
failure is not shrunk (shrinking a killed mutant's counterexample costs a minute and
tells nothing), and nothing is written to the example database.
"""
from hypothesis import Phase, settings

settings.register_profile('mutation', derandomize=True, deadline=None, database=None,
                          phases=[Phase.explicit, Phase.reuse, Phase.generate])
