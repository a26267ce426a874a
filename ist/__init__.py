"""Independent Skill Transfer (Tian et al., IJCAI 2020): the library behind the DVC pipeline.

Modules: ``bodies`` (HalfCheetah, Walker2d: what each body is), ``envs`` (the source and target envs, on
either body), ``sac`` (the one SAC), ``diayn``
(skill discovery), ``collect`` (Eq. 3-4), ``ica`` (PCA + FastICA, Eq. 5-7), ``distill``
(Eq. 8-9), ``transfer`` (IST, PST, PSS, SAC), ``report`` (Table 1 and figures).
"""

__version__ = "0.1.0"
