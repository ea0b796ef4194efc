"""What facemap keeps on disk: fit files (:mod:`.fitfile`) and the fit cache (:mod:`.fitcache`).

The rig cache sits with the rig (:mod:`facemap.rig.cache`), beside the fits; atomic file
writes are :mod:`facemap.files`.
"""
