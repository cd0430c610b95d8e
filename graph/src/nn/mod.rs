//! The building blocks the networks (both U-Nets, the ViT) share, each declared once: a
//! module's constructor takes a [`Scope`] and names its parameters with their shapes
//! ([`scope`]); its `forward` records its nodes into a [`Builder`] reading the tensors loaded
//! for those parameters. A network is its constructor (the parameter tree, top to bottom, as in
//! the official code) plus its forward.

mod attention;
mod layers;
mod resnet;
mod scope;
mod sparse;
mod stacked;
mod tokens;

pub use attention::{CrossAttention, CrossInputs, SelfAttention};
pub use layers::{folded_name, Builder, ColumnsOf, Conv, ConvExtra, Linear, Mlp, Norm, TimeEmbedding};
pub use resnet::{Conditioning, ResnetBlock, SparseResnetBlock};
pub use scope::{declare, Init, Param, ParamList, Scope, Spec, Tensors};
pub use sparse::{SparseConvLayer, SparseExtra, SparseNorm, SparsePointwise};
pub use stacked::{stack_rows, StackedLinears};
pub use tokens::{transposed_name, LayerNorm};
