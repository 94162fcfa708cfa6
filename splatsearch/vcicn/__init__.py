"""VCICN, the View-Consistent Image Completion Network (paper IV.D, V): a multi-view inpainting
diffusion model (SD-inpainting UNet + motion modules + Ref-KV), its pipeline, and weight conversion.

Import the parts from their modules (``splatsearch.vcicn.pipeline``, ``.build``, ...): importing this
package pulls in no torch.
"""
