// Which sanitizer this build runs under (gcc defines __SANITIZE_*__, clang
// answers __has_feature). Under ASan or TSan every allocation carries
// redzones or shadow memory, so tests that measure resident memory read
// these to skip the measurement (never the behaviour).
#pragma once

#if defined(__has_feature)
#define VOXCAP_HAS_FEATURE(x) __has_feature(x)
#else
#define VOXCAP_HAS_FEATURE(x) 0
#endif

namespace voxcap {

#if defined(__SANITIZE_ADDRESS__) || VOXCAP_HAS_FEATURE(address_sanitizer)
inline constexpr bool kAddressSanitized = true;
#else
inline constexpr bool kAddressSanitized = false;
#endif

#if defined(__SANITIZE_THREAD__) || VOXCAP_HAS_FEATURE(thread_sanitizer)
inline constexpr bool kThreadSanitized = true;
#else
inline constexpr bool kThreadSanitized = false;
#endif

inline constexpr bool kSanitized = kAddressSanitized || kThreadSanitized;

}  // namespace voxcap
