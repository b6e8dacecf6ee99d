//! Optical ground truth (METHOD.md section 8): rigid registration of the markers onto the
//! object ([`rigid`]), the clock offset between the recordings ([`clock`]), the object's
//! track and each sensor's truth ([`track`]), the registration of the lab frame onto the
//! transmitter frame ([`registration`]), that registration and the clock offset refined
//! jointly against the corrected poses ([`joint`]) and the absolute errors ([`absolute`]). Pure
//! cores: the ingest (`ingest::optical`), the fit (constants from the truth) and apply
//! (absolute errors) read and write their files.

pub mod absolute;
pub mod clock;
pub mod joint;
pub mod registration;
pub mod rigid;
pub mod track;
