"""Objects: the mesh model, mesh import and the object catalogue.

``shared.objects.model``        :class:`ObjectModel`, :class:`MassProperties`
``shared.objects.mesh_import``  :func:`import_mesh` (OBJ, STL, PLY, URDF -> cleaned model)
``shared.objects.catalogue``    :class:`Catalogue`, :class:`ObjectEntry`
``shared.objects.builtin``      the built-in training objects from ``pybullet_data``
"""
