"""The judge: how well the tracker did, and what is written about it.

``metrics`` (truth and estimate arrays to numbers), ``stats`` (spread over seeds), ``gate``
(the regression gate against the committed baseline), ``report`` (a run's and a sweep's HTML
and Markdown pages) and ``export`` (a run's points for biomechanics tools).
"""
